"""Writes `ur5.xml` (the bare CB-series UR5) and `lift_scene.xml` (arm, gripper, table, cube).

This script owns every number in the two MJCF files: it turns the standard-DH table of SPEC
section 1 into a MuJoCo body tree, derives the solid-cylinder inertia tensors, and writes the
derivation into the files as comments. The XML files are committed; a test re-runs `render()`
and checks that they are what this script writes, so the two can never drift apart.

Run from the project root:  python assets/generate.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from vicjax.arm_model import (  # noqa: E402
    ARMATURE,
    CUBE_HALF,
    CYLINDERS,
    FINGER_COM_Z,
    FINGER_INERTIA,
    FINGER_MASS,
    LINK_COM,
    LINK_MASS,
    PAD_HALF,
    PALM_HALF,
    PALM_MASS,
    STROKE,
    box_inertia,
    cylinder_inertia,
)
from vicjax.kinematics import Q_HOME, TOOL_LENGTH, UR5_A, UR5_ALPHA, UR5_D  # noqa: E402

# --- SPEC section 1: the UR5's masses, centres of mass, inertia approximations and the gripper
# come from the law's own model of the arm (vicjax.arm_model), so the scene and the model can
# never disagree; this script only turns them into MJCF.
MASS, COM = LINK_MASS, LINK_COM
# (a, d, alpha, mass, com) per link; the geometry comes from vicjax.kinematics.
DH = tuple(zip(UR5_A, UR5_D, UR5_ALPHA, MASS, COM, strict=True))
JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
TORQUE_LIMIT = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
JOINT_LIMIT = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
# Viscous joint friction (N m s/rad); small, so the law's model of the arm stays nearly exact.
JOINT_DAMPING = (0.5, 0.5, 0.5, 0.2, 0.2, 0.2)
# Joint position servos of the `admittance` interface: kp (N m/rad), kv (N m s/rad).
SERVO_KP = (4000.0, 4000.0, 4000.0, 500.0, 500.0, 500.0)
SERVO_KV = (300.0, 300.0, 300.0, 25.0, 25.0, 25.0)

# --- gripper, cube, table (SPEC section 1) ---------------------------------------------------
FINGER_FORCE = 60.0  # N, the force-limited finger servo: squeeze per pad
FINGER_KP = 4000.0
FINGER_KV = 40.0
FRICTION = 1.0
HOME = Q_HOME


def _f(x: float) -> str:
    s = f"{x:.9g}" if abs(x) > 1e-12 else "0"
    return "0" if s == "-0" else s


def _v(xs) -> str:
    return " ".join(_f(float(x)) for x in xs)


def _rx(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def link_inertial(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and inertia of link i+1 in its MuJoCo body frame.

    Body i+1's frame is DH frame i rotated by q_{i+1} about z_i (the joint sits at the body's
    origin); DH frame i+1 is then body frame * Tz(d) Tx(a) Rx(alpha). A vector v given in DH
    frame i+1 is Rx(alpha) v + (a, 0, d) in the body frame, and a tensor I is Rx I Rx^T.
    """
    a, d, alpha, mass, com = DH[i]
    r = _rx(alpha)
    pos = r @ np.array(com) + np.array([a, 0.0, d])
    radius, length, axis = CYLINDERS[i]
    inertia = r @ cylinder_inertia(mass, radius, length, axis) @ r.T
    return pos, inertia


def _fullinertia(inertia: np.ndarray) -> str:
    i = inertia
    return _v((i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))


def _quat_rx(alpha: float) -> str:
    return _v((math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0))


def _arm_body(i: int, indent: str, gripper: str) -> str:
    """MJCF for link i+1 and everything after it."""
    a, d, alpha, mass, com = DH[i]
    name = f"link{i + 1}"
    if i == 0:
        # World frame = base_link; UR's DH base frame is base_link rotated by pi about z.
        placement = 'pos="0 0 0" quat="0 0 0 1"'
    else:
        pa, _pd, palpha, _m, _c = DH[i - 1]
        placement = f'pos="{_v((pa, 0.0, _pd))}" quat="{_quat_rx(palpha)}"'
    pos, inertia = link_inertial(i)
    radius, length, axis = CYLINDERS[i]
    lim = JOINT_LIMIT[i]
    lines = [
        f'{indent}<body name="{name}" {placement}>',
        f"{indent}  <!-- link {i + 1}: a={_f(a)} d={_f(d)} alpha={_f(alpha)}, m={_f(mass)} kg,",
        f"{indent}       com in DH frame {i + 1} = ({_v(com)}) -> body frame"
        f" Rx(alpha) com + (a,0,d) = ({_v(pos)}).",
        f"{indent}       Solid cylinder r={_f(radius)} m, L={_f(length)} m along {axis}_{i + 1}:"
        f" I_axial = m r^2/2 = {_f(mass * radius**2 / 2)},",
        f"{indent}       I_transverse = m (3 r^2 + L^2)/12 = {_f(mass * (3 * radius**2 + length**2) / 12)};"
        f" rotated into the body frame by Rx(alpha). -->",
        f'{indent}  <inertial pos="{_v(pos)}" mass="{_f(mass)}" fullinertia="{_fullinertia(inertia)}"/>',  # noqa: E501
        f'{indent}  <joint name="{JOINTS[i]}" axis="0 0 1" range="{_f(-lim)} {_f(lim)}"'
        f' armature="{_f(ARMATURE[i])}" damping="{_f(JOINT_DAMPING[i])}"'
        f' actuatorfrcrange="{_f(-TORQUE_LIMIT[i])} {_f(TORQUE_LIMIT[i])}"/>',
    ]
    # Visual shell: a cylinder around the joint axis, and one along the link for links 2, 3.
    lines.append(f'{indent}  <geom class="visual" type="cylinder" size="{_f(radius)} {_f(0.06)}"/>')
    if abs(a) > 0:
        lines.append(
            f'{indent}  <geom class="visual" type="capsule" size="{_f(radius * 0.8)}"'
            f' fromto="0 0 {_f(pos[2])} {_f(a)} 0 {_f(pos[2])}"/>'
        )
    elif abs(d) > 0:
        lines.append(
            f'{indent}  <geom class="visual" type="capsule" size="{_f(radius * 0.8)}"'
            f' fromto="0 0 0 0 0 {_f(d)}"/>'
        )
    if i + 1 < len(DH):
        lines.append(_arm_body(i + 1, indent + "  ", gripper))
    else:
        lines.append(
            f'{indent}  <site name="flange" pos="0 0 {_f(d)}" size="0.01" rgba="1 0 0 1"/>'
        )
        if gripper:
            lines.append(gripper.replace("\n", "\n" + indent + "  ").rstrip(" "))
            lines[-1] = indent + "  " + lines[-1]
    lines.append(f"{indent}</body>")
    return "\n".join(line for line in lines if line)


def _gripper() -> str:
    """Parallel two-finger gripper at the flange (DH frame 6); fingers close along y_6."""
    d6 = DH[5][1]
    pz = TOOL_LENGTH - PAD_HALF[2]  # finger body origin: pad centre sits at the TCP depth
    px, py, pzh = PAD_HALF
    half = STROKE / 2
    fingers = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        fingers.append(
            f"""<body name="finger_{side}" pos="0 {_f(sign * py)} {_f(pz + PAD_HALF[2])}">
  <inertial pos="0 0 {_f(FINGER_COM_Z)}" mass="{_f(FINGER_MASS)}" diaginertia="{_v(FINGER_INERTIA)}"/>
  <joint name="finger_{side}" type="slide" axis="0 {_f(sign)} 0" range="0 {_f(half)}"
         armature="0.05" damping="2"/>
  <geom class="visual" type="box" size="{_v((px, py, 0.05))}" pos="0 0 -0.05"/>
  <geom name="pad_{side}" class="pad" type="box" size="{_v(PAD_HALF)}"/>
</body>"""
        )
    total = PALM_MASS + 2 * FINGER_MASS
    return f"""<!-- gripper: palm {_f(PALM_MASS)} kg + 2 fingers x {_f(FINGER_MASS)} kg = {_f(total)} kg,
     stroke 0-{_f(STROKE * 1000)} mm, TCP {_f(TOOL_LENGTH)} m below the flange. A finger joint is the
     distance of its pad's inner face from the centre line, so the opening is twice it. -->
<body name="gripper" pos="0 0 {_f(d6)}">
  <inertial pos="0 0 {_f(PALM_HALF[2])}" mass="{_f(PALM_MASS)}"
            diaginertia="{_v(box_inertia(PALM_MASS, PALM_HALF))}"/>
  <geom class="visual" type="box" size="{_v(PALM_HALF)}" pos="0 0 {_f(PALM_HALF[2])}"/>
  <site name="tcp" pos="0 0 {_f(TOOL_LENGTH)}" size="0.008" rgba="0 1 0 1"/>
  {fingers[0].replace(chr(10), chr(10) + "  ")}
  {fingers[1].replace(chr(10), chr(10) + "  ")}
</body>
"""


_HEADER = """<!-- Generated by assets/generate.py from SPEC section 1; edit the script, not this file.
     World frame = the UR5's base_link (UR's DH base frame rotated by pi about z).
     Body linkN's frame is DH frame N-1 turned by joint N about its z axis; the site `flange`
     is DH frame 6. -->"""

_DEFAULTS = """  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.6 0.65 0.7 1"/>
    </default>
    <default class="pad">
      <geom contype="0" conaffinity="0" group="2" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>"""


def _actuators(with_gripper: bool) -> str:
    lines = ["  <actuator>", "    <!-- `admittance` interface: joint position servos -->"]
    for j, kp, kv in zip(JOINTS, SERVO_KP, SERVO_KV, strict=True):
        lines.append(
            f'    <position name="servo_{j}" joint="{j}" kp="{_f(kp)}" kv="{_f(kv)}" group="1"/>'
        )
    lines.append("    <!-- `torque` interface: joint torque motors, limits from SPEC section 1 -->")
    for j, t in zip(JOINTS, TORQUE_LIMIT, strict=True):
        lines.append(
            f'    <motor name="motor_{j}" joint="{j}" ctrlrange="{_f(-t)} {_f(t)}" group="2"/>'
        )
    if with_gripper:
        lines.append(
            "    <!-- fingers: force-limited position servos with damping (a bare force motor"
            " tunnels through the cube) -->"
        )
        for side in ("left", "right"):
            lines.append(
                f'    <position name="finger_{side}" joint="finger_{side}" kp="{_f(FINGER_KP)}"'
                f' kv="{_f(FINGER_KV)}" ctrlrange="0 {_f(STROKE / 2)}"'
                f' forcerange="{_f(-FINGER_FORCE)} {_f(FINGER_FORCE)}" group="3"/>'
            )
    lines.append("  </actuator>")
    return "\n".join(lines)


_OPTION = """  <!-- 2 ms steps; implicitfast treats the servos' velocity gains implicitly. An elliptic cone
       with impratio 10 keeps a 4 kg cube from sliding in a 60 N grip (SPEC section 1).
       ls_iterations: C MuJoCo counts each cost evaluation of a Newton line search against it,
       and a search that runs out leaves that step's contact solve unconverged; MJX counts
       bracketing rounds of three evaluations. A 3.5-5 kg lift-off needs up to 28, so at 10 C
       MuJoCo threw the cube out of the grip where MJX held it (issue 14). -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"
          iterations="10" ls_iterations="30">
    <flag warmstart="disable"/>
  </option>"""


_OPTION_ARM = """  <!-- 2 ms steps; implicitfast treats the servos' velocity gains implicitly. No contacts. -->
  <option timestep="0.002" integrator="implicitfast"/>"""


def render_ur5() -> str:
    body = _arm_body(0, "    ", gripper="")
    keyq = _v(HOME)
    return f"""{_HEADER}
<mujoco model="ur5">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
{_OPTION_ARM}
{_DEFAULTS}
  <worldbody>
    <body name="base_link">
      <!-- the base housing is fixed to the world: its mass never enters the dynamics -->
      <geom class="visual" type="cylinder" size="0.075 0.04" pos="0 0 0.04"/>
{body}
    </body>
  </worldbody>
{_actuators(with_gripper=False)}
  <keyframe>
    <key name="home" qpos="{keyq}"/>
  </keyframe>
</mujoco>
"""


def render_scene() -> str:
    body = _arm_body(0, "    ", gripper=_gripper())
    c = CUBE_HALF
    cube_inertia = 1.0 * (2 * c) ** 2 / 6
    return f"""{_HEADER}
<mujoco model="ur5_lift">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
{_OPTION}
{_DEFAULTS}
  <worldbody>
    <light pos="0.5 0 2" dir="0 0 -1"/>
    <geom name="table" type="plane" size="1 1 0.01" rgba="0.8 0.75 0.65 1" contype="0"
          conaffinity="0"/>
    <body name="base_link">
      <geom class="visual" type="cylinder" size="0.075 0.04" pos="0 0 0.04"/>
{body}
    </body>
    <!-- 5 cm cube; its mass (1 kg here) is set per environment, with inertia m (2c)^2/6 -->
    <body name="cube" pos="0.45 0 {_f(c)}">
      <freejoint name="cube"/>
      <inertial pos="0 0 0" mass="1" diaginertia="{_v((cube_inertia,) * 3)}"/>
      <geom name="cube" type="box" size="{_v((c, c, c))}" rgba="0.8 0.2 0.2 1" contype="0"
            conaffinity="0"/>
    </body>
  </worldbody>
  <!-- Only fingers, cube and table touch: explicit primitive pairs, nothing else collides. -->
  <contact>
    <pair geom1="pad_left" geom2="cube" friction="{_f(FRICTION)} {_f(FRICTION)} 0.005 0.0001 0.0001"/>
    <pair geom1="pad_right" geom2="cube" friction="{_f(FRICTION)} {_f(FRICTION)} 0.005 0.0001 0.0001"/>
    <pair geom1="cube" geom2="table" friction="{_f(FRICTION)} {_f(FRICTION)} 0.005 0.0001 0.0001"/>
  </contact>
  <!-- The fingers are coupled like a real parallel gripper's linkage, so the cube stays centred
       instead of drifting sideways between two independent servos. -->
  <equality>
    <joint joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0" solref="0.004 1"/>
  </equality>
{_actuators(with_gripper=True)}
  <keyframe>
    <key name="home" qpos="{_v(HOME)} {_f(STROKE / 2)} {_f(STROKE / 2)} 0.45 0 {_f(c)} 1 0 0 0"/>
  </keyframe>
</mujoco>
"""


def main() -> None:
    here = Path(__file__).resolve().parent
    (here / "ur5.xml").write_text(render_ur5())
    (here / "lift_scene.xml").write_text(render_scene())


if __name__ == "__main__":
    main()
