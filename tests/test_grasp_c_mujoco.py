"""The grasp holds in C MuJoCo (`mujoco.mj_step`, no MJX) through the lift-off, at the scene's
own settings: a 4 kg and a 1 kg cube, grasped as the lift episode starts them, stay within a
few mm of the TCP while the servos raise it by LIFT_HEIGHT in one control period and hold it.

Catches issue 14. With `ls_iterations="10"` C MuJoCo's Newton line search runs out during a
heavy lift-off (a 3.5-4 kg cube needs up to 26 cost evaluations; C counts every evaluation
against the cap, MJX counts rounds of three), that step's contact solve ends unconverged
(gradient ~10 instead of ~1e-12), and its impulse pushes the fingers open and throws the cube
out: 5 of the 16 lifts below lose a 4 kg cube (thrown at up to 8.6 m/s; one more ends 9.7 mm
off), while MJX held every 4 kg lift it was given within 6.7 mm, as C MuJoCo does once the
searches may run to 30 (6.8 mm). A 1 kg cube rarely needs more than 10 evaluations (at most
17) and holds either way. Nothing here compiles MJX; the start comes from the environment's
own IK (a small jitted DH program) and `robot.grasp_qpos`, through `UR5Env._grasped`.

The host model is the C MuJoCo engine's own world for that mass (`HostWorlds.models`: the cube's
body_mass and body_inertia, then `mj_setConst`). Without mj_setConst C MuJoCo keeps the
compiled 1 kg mass matrix of the cube (a `body_simple` body's M comes from dof_M0) under a 4 kg
weight, and every 4 kg lift explodes whatever the solver settings; `_host_model` checks that
the mass matrix really changed.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vicjax import env as E
from vicjax import robot
from vicjax.env.engine_mujoco import HostWorlds

GRID = 4  # cube positions per axis over the spawn area: GRID**2 lifts per mass
HOLD_S = 0.3  # s the raised target is held after the move
MAX_OFFSET = 0.010  # m, cube centre from the TCP (a held lift-off stays under ~7 mm)
MAX_REL_SPEED = 0.5  # m/s, cube relative to the TCP (held: ~0.1; thrown: 1.5 to 9)


@pytest.fixture(scope="module", autouse=True)
def quiet_mujoco():
    """MuJoCo's warnings (a thrown cube's 'Nan, Inf or huge value') go to a list, not to stderr
    and MUJOCO_LOG.TXT in the working directory; the lifts read them from MjData.warning."""
    old, seen = mujoco.get_mju_user_warning(), []
    mujoco.set_mju_user_warning(seen.append)
    yield seen
    mujoco.set_mju_user_warning(old)


@pytest.fixture(scope="module")
def scene():
    """The lift environment (its robot, IK and timing) and a jitted grasp: (q, qpos) of the
    arm by IK from q_home with the cube centred between the closed fingers at a point."""
    env = E.UR5Env.create(E.EnvConfig(phase="lift", interface="admittance", num_envs=1))
    return env, jax.jit(env._grasped)


def _host_model(r: robot.Robot, mass: float) -> mujoco.MjModel:
    """The C MuJoCo engine's world for a cube of `mass` kg (the scene's options, its cube's
    mass and inertia written and mj_setConst run, as every world of a batch gets them)."""
    m = HostWorlds(r, nthread=1).models(np.array([mass]))[0]
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    np.testing.assert_allclose(np.diag(full)[r.cube_dof[:3]], mass)  # not the compiled 1 kg
    return m


def _lift(env, grasp, m: mujoco.MjModel, point) -> dict:
    """Grasped at rest at `point` as the lift episode starts, then the servo target moves
    linearly to the IK solution LIFT_HEIGHT above over control_dt (as the admittance
    interfaces' `servo_targets` stream it) and is held for HOLD_S. Returns the worst cube-TCP
    offset and relative speed."""
    r, cfg = env.robot, env.cfg
    q0, qpos = (np.asarray(x, np.float64) for x in grasp(jnp.asarray(point, jnp.float32)))
    top = np.asarray(point) + np.array([0.0, 0.0, E.LIFT_HEIGHT])
    q1 = np.asarray(grasp(jnp.asarray(top, jnp.float32))[0], np.float64)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.ctrl[:] = 0.0  # fingers closed: the force-limited servos squeeze
    d.ctrl[r.arm_act] = q0
    n_move = cfg.substeps
    n = n_move + int(round(HOLD_S / m.opt.timestep))
    pads = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"pad_{s}") for s in ("left", "right")}
    cube_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    v_cube, v_tcp = np.zeros(6), np.zeros(6)
    worst = dict(offset=0.0, rel_speed=0.0)
    for i in range(n):
        d.ctrl[r.arm_act] = q0 + min((i + 1) / n_move, 1.0) * (q1 - q0)
        mujoco.mj_step(m, d)
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            worst.update(offset=np.inf, rel_speed=np.inf)
            break
        off = np.linalg.norm(d.xpos[r.cube_body] - d.site_xpos[r.tcp_site])
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, r.cube_body, v_cube, 0)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, r.tcp_site, v_tcp, 0)
        worst["offset"] = max(worst["offset"], off)
        worst["rel_speed"] = max(worst["rel_speed"], np.linalg.norm(v_cube[3:] - v_tcp[3:]))
    touching = {
        int(g)
        for c in d.contact[: d.ncon]
        for g in (c.geom1, c.geom2)
        if cube_geom in (c.geom1, c.geom2) and c.dist < 0
    }
    worst["gripped"] = pads <= touching  # both pads still press on the cube at the end
    worst["warnings"] = int(sum(w.number for w in d.warning))
    return worst


@pytest.mark.parametrize("mass", [4.0, 1.0])
def test_cube_stays_in_the_grip_through_the_lift_off(scene, mass):
    env, grasp = scene
    m = _host_model(env.robot, mass)
    # the scene's own settings: nothing in the model's options is touched
    ref = env.robot.mj_model.opt
    assert (m.opt.iterations, m.opt.ls_iterations, m.opt.timestep) == (
        ref.iterations,
        ref.ls_iterations,
        ref.timestep,
    )
    lo, hi = E.CUBE_SPAWN_LOW, E.CUBE_SPAWN_HIGH
    points = [
        (x, y, env.robot.cube_half)
        for x in np.linspace(lo[0], hi[0], GRID)
        for y in np.linspace(lo[1], hi[1], GRID)
    ]
    results = [(p, _lift(env, grasp, m, p)) for p in points]
    bad = [
        (p, w)
        for p, w in results
        if not (
            w["offset"] < MAX_OFFSET
            and w["rel_speed"] < MAX_REL_SPEED
            and w["gripped"]
            and w["warnings"] == 0
        )
    ]
    worst = max(w["offset"] for _, w in results)
    assert not bad, (
        f"{len(bad)} of {len(points)} lift-offs of a {mass:g} kg cube lost it in C MuJoCo "
        f"(ls_iterations={m.opt.ls_iterations}); worst offset {1e3 * worst:.1f} mm; first: "
        f"cube at {np.round(bad[0][0], 3)}: offset {1e3 * bad[0][1]['offset']:.1f} mm, "
        f"relative speed {bad[0][1]['rel_speed']:.2f} m/s, gripped {bad[0][1]['gripped']}, "
        f"warnings {bad[0][1]['warnings']}"
    )
