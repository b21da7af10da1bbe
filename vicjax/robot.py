"""The UR5 lift scene: loading the host model for an interface, and name resolution.

Owns every contact with MuJoCo's names and indices: the scene is loaded once (as a host
`MjModel`, with the interface's actuators and servos set up), names are resolved to index
arrays once, and the rest of vicjax works with those arrays. The physics engines
(`vicjax.env.engine_mjx`, `vicjax.env.engine_mujoco`) build their worlds from the model this
module loads; the law's inputs come from `vicjax.arm_model`, not from here.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from vicjax.kinematics import tcp_pose

INTERFACES = ("admittance", "torque")
# The admittance interface's joint position servos: "plain" as the scene writes them (they sag
# under the arm's own weight: a position servo's steady-state error is g(q) / kp), "gravcomp"
# the same servos with the gravity torque of the arm and gripper added (MuJoCo's body gravcomp,
# routed through the actuators), so they do not sag under the arm's own weight.
SERVOS = ("plain", "gravcomp")
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
FINGERS = ("finger_left", "finger_right")
MAX_CUBE_MASS = 5.0  # kg; the gripper's friction margin is sized for 4 kg (SPEC section 1)


def assets_dir() -> Path:
    """The project's `assets/` folder (override with the VICJAX_ASSETS environment variable)."""
    env = os.environ.get("VICJAX_ASSETS")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "assets"


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A loaded scene: the host MjModel and the resolved index arrays."""

    mj_model: mujoco.MjModel
    interface: str
    arm_qpos: np.ndarray  # (6,) qpos addresses of the arm joints
    arm_dof: np.ndarray  # (6,) dof addresses of the arm joints
    finger_qpos: np.ndarray  # (2,)
    finger_dof: np.ndarray  # (2,)
    cube_qpos: np.ndarray  # (7,) position then quaternion of the cube's free joint
    cube_dof: np.ndarray  # (6,)
    cube_body: int
    tcp_site: int
    tcp_body: int
    flange_site: int
    arm_act: np.ndarray  # (6,) actuators the interface drives (servos or motors)
    finger_act: np.ndarray  # (2,)
    torque_limit: np.ndarray  # (6,) N m
    finger_open: float  # joint value of a fully open finger (m)
    cube_half: float  # m
    ref_cube_mass: float  # kg, the mass written in the scene file
    servo: str  # one of SERVOS ("plain" for the torque interface)
    servo_kp: np.ndarray  # (6,) N m/rad, the arm servos' position gains, as the scene writes them

    @property
    def timestep(self) -> float:
        return float(self.mj_model.opt.timestep)


def _id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise ValueError(f"scene has no {kind.name[6:].lower()} named {name!r}")
    return int(i)


def load(
    interface: str = "admittance",
    *,
    timestep: float | None = None,
    scene: str | Path | None = None,
    servo: str = "plain",
    additions=None,
) -> Robot:
    """Loads the lift scene once and resolves every name the rest of vicjax uses.

    interface: "admittance" keeps the joint position servos and silences the torque motors;
    "torque" zeroes the servos' gains so that only the motors act on the arm.
    servo (admittance only): "plain" or "gravcomp" (see SERVOS): with "gravcomp" every body
    the arm carries (its links, the gripper, the fingers; not the cube, which is held by
    friction) gets gravcomp = 1 and the arm joints actuatorgravcomp, so MJX adds g(q) of those
    bodies to the servos' torque at every physics step, clamped with it to the joints'
    actuator force range. The law's gamma = J^-T g is unchanged (qfrc_bias ignores gravcomp).
    additions: a task's own parts of the scene (`additions(spec)` edits the `mujoco.MjSpec`
    before it compiles: sites, sensors), so a task that needs none leaves the scene as written.
    """
    if interface not in INTERFACES:
        raise ValueError(f"interface must be one of {INTERFACES}, got {interface!r}")
    if servo not in SERVOS:
        raise ValueError(f"servo must be one of {SERVOS}, got {servo!r}")
    if servo != "plain" and interface != "admittance":
        raise ValueError(f"servo {servo!r} needs the admittance interface's servos")
    path = Path(scene) if scene is not None else assets_dir() / "lift_scene.xml"
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    if servo == "gravcomp" or additions is not None:
        spec = mujoco.MjSpec.from_file(str(path))
        if servo == "gravcomp":
            _gravcomp(spec)
        if additions is not None:
            additions(spec)
        m = spec.compile()
    else:
        m = mujoco.MjModel.from_xml_path(str(path))
    if timestep is not None:
        if not timestep > 0:
            raise ValueError(f"timestep must be > 0 s, got {timestep}")
        m.opt.timestep = timestep
    jnt = [_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    fjnt = [_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in FINGERS]
    cube_j = _id(m, mujoco.mjtObj.mjOBJ_JOINT, "cube")
    servos = [_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo_{n}") for n in ARM_JOINTS]
    motors = [_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor_{n}") for n in ARM_JOINTS]
    fact = [_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in FINGERS]
    servo_kp = np.array(m.actuator_gainprm[servos, 0])  # before the torque interface zeroes it
    if interface == "torque":
        # A position servo's force is kp (ctrl - q) - kv qdot; zero gain and bias remove it.
        m.actuator_gainprm[servos, 0] = 0.0
        m.actuator_biasprm[servos, :3] = 0.0
    tcp = _id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    cube_body = _id(m, mujoco.mjtObj.mjOBJ_BODY, "cube")
    cube_geom = _id(m, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    return Robot(
        mj_model=m,
        interface=interface,
        arm_qpos=np.array([m.jnt_qposadr[j] for j in jnt]),
        arm_dof=np.array([m.jnt_dofadr[j] for j in jnt]),
        finger_qpos=np.array([m.jnt_qposadr[j] for j in fjnt]),
        finger_dof=np.array([m.jnt_dofadr[j] for j in fjnt]),
        cube_qpos=np.arange(7) + m.jnt_qposadr[cube_j],
        cube_dof=np.arange(6) + m.jnt_dofadr[cube_j],
        cube_body=cube_body,
        tcp_site=tcp,
        tcp_body=int(m.site_bodyid[tcp]),
        flange_site=_id(m, mujoco.mjtObj.mjOBJ_SITE, "flange"),
        arm_act=np.array(servos if interface == "admittance" else motors),
        finger_act=np.array(fact),
        torque_limit=np.array([m.jnt_actfrcrange[j, 1] for j in jnt]),
        finger_open=float(m.jnt_range[fjnt[0], 1]),
        cube_half=float(m.geom_size[cube_geom, 0]),
        ref_cube_mass=float(m.body_mass[cube_body]),
        servo=servo,
        servo_kp=servo_kp,
    )


def _gravcomp(spec: mujoco.MjSpec) -> None:
    """Gravity compensation on the arm's subtree. It must be set in the spec: MuJoCo counts
    gravcomp bodies at compile time (MJX's flg_gravcomp), so writing body_gravcomp into a
    compiled model has no effect."""
    first = spec.body(_ARM_ROOT)
    for b in [first, *first.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
        b.gravcomp = 1.0
    for name in ARM_JOINTS:
        spec.joint(name).actgravcomp = True  # through the servos, within their force range


def add_touch_under(spec: mujoco.MjSpec, geom: str, name: str, margin: float, half_thick: float):
    """A touch sensor `name` under the box `geom` (a task's scene addition): the sum of the
    normal forces of its body's contacts whose points lie in a slab under the box's bottom face,
    `margin` larger than the face on every side and `half_thick` thick each way of it, N."""
    g = spec.geom(geom)
    hx, hy, hz = (float(v) for v in g.size[:3])
    pos = [float(g.pos[0]), float(g.pos[1]), float(g.pos[2]) - hz]
    g.parent.add_site(
        name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx + margin, hy + margin, half_thick],
        pos=pos, group=5,
    )  # fmt: skip
    spec.add_sensor(
        name=name, type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=name,
    )  # fmt: skip


def sensor_adr(robot: Robot, name: str) -> int:
    """Where the sensor `name` reads in sensordata (ValueError if the scene has none)."""
    return int(robot.mj_model.sensor_adr[_id(robot.mj_model, mujoco.mjtObj.mjOBJ_SENSOR, name)])


_ARM_ROOT = "link1"  # the first moving body of the arm; the gripper and fingers lie below it


def check_cube_mass(mass, num_envs: int | None = None) -> np.ndarray:
    """Host-side validation of concrete cube masses: finite, in (0, 5] kg, shape () or (N,)."""
    arr = np.asarray(mass, dtype=np.float64)
    if arr.ndim > 1 or (num_envs is not None and arr.shape not in ((), (num_envs,))):
        want = "a scalar" if num_envs is None else f"a scalar or shape ({num_envs},)"
        raise ValueError(f"cube mass must be {want} (one per environment), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0) or np.any(arr > MAX_CUBE_MASS):
        raise ValueError(
            f"cube mass must lie in (0, {MAX_CUBE_MASS:g}] kg, got {arr.min():.4g}..{arr.max():.4g}"
        )
    return arr


def grasp_qpos(robot: Robot, q_arm, squeeze: float = 5e-4):
    """Full qpos with the arm at q_arm and the cube centred between closed fingers at the TCP.

    The fingers start `squeeze` metres inside the cube faces so the grip is loaded from the
    first step. q_arm must put the TCP in the grasp orientation (fingers parallel to the faces).
    """
    p, _ = tcp_pose(q_arm)
    qpos = jnp.asarray(robot.mj_model.qpos0, dtype=q_arm.dtype)
    qpos = qpos.at[robot.arm_qpos].set(q_arm)
    qpos = qpos.at[robot.finger_qpos].set(robot.cube_half - squeeze)
    cube = jnp.concatenate([p, jnp.array([1.0, 0.0, 0.0, 0.0], dtype=q_arm.dtype)])
    return qpos.at[robot.cube_qpos].set(cube)
