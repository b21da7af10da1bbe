"""The two physics engines agree: MJX and C MuJoCo step the same worlds alike, and the C
engine's host side keeps every world its own cube mass.

Agreement (one MJX and one C program per interface, shared through functools.cache): four
lift episodes from the same start (a cube grasped on the table, the thesis's goal 22 cm up),
1 kg and 4 kg, each mass under a constant stiffness and under a random action sequence, the
same actions on both engines; torque (lift_vic's law: K up to 1800 N/m, xi 0.2, 10 control
steps of 0.1 s) and admittance (the thesis code's law with its 0.2 s move and 0.3 s settle, 6
control steps). The TCP path is compared after every control step, and the cube's seat in
the fingers (its centre's distance from the TCP).

Tolerance. The engines differ only in arithmetic (MJX in float32, C MuJoCo in float64) and in
when their contact solvers stop (C counts each line-search evaluation, MJX rounds of three).
Both move the cube's seat in the grip by a fraction of a millimetre (the grasp test saw 6.64
against 6.75 mm of slip over a lift-off; measured here, 2026-12-15: at most 0.27 mm), and
the TCP, which the law holds on the same path, by as little (at most 0.38 mm over 28 to
225 mm of travel). PATH_TOL = 1 mm and SEAT_TOL = 0.5 mm leave room for other CPUs' float32
rounding, and each bug below breaks the test (planted in the C engine and measured,
2026-12-15):

- the cube's mass set without mj_setConst in C (a 4 kg cube with the 1 kg cube's mass
  matrix): the TCP paths part by 19 mm, in both interfaces;
- a solver option that differs between the two: C MuJoCo at ls_iterations 10 (as before issue
  14) drops a cube under the torque law and moves the admittance path 1.7 mm; a pyramidal cone
  1.2 / 6.1 mm; impratio 1 lets the cube slide over 1 cm in the grip;
- the torque law fed from a stale state (computed once per control step instead of at every
  physics step): a cube is lost;
- a substep count off by one (one physics step too many): the torque path moves 2.4 mm (the
  admittance interface's settle hides it: its arm is at rest by then).
"""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vicjax import dynamics as dyn
from vicjax import env as E
from vicjax import kinematics
from vicjax.env.engine_mjx import MjxEngine, with_cube_mass
from vicjax.env.engine_mujoco import HostWorlds, MujocoEngine

pytestmark = pytest.mark.xdist_group("engines")  # one worker compiles the MJX programs once

MASSES = np.array([1.0, 4.0, 1.0, 4.0], np.float32)  # constant K for envs 0, 1; random for 2, 3
PATH_TOL = 1e-3  # m
SEAT_TOL = 5e-4  # m


def _case(interface):
    if interface == "torque":
        cfg = dict(interface="torque", control_dt=0.1)
        params = E.EnvParams(law=dyn.LawParams(k_low=0.0, k_high=1800.0, xi=0.2))
        return cfg, params._replace(end_on_success=False), 10
    cfg = dict(interface="admittance", law="thesis_code", control_dt=0.2, settle_dt=0.3)
    return cfg, E.EnvParams(end_on_success=False), 6


def _actions(steps):
    a = np.ones((steps, 4, 3), np.float32)  # K at the top of the range on every axis
    a[:, 2:] = np.random.default_rng(0).uniform(-1.0, 1.0, (steps, 2, 3))
    return jnp.asarray(a)


_tcp = jax.jit(jax.vmap(lambda q: kinematics.tcp_pose(q)[0]))


def rollout(env, params, steps):
    """(TCP positions (steps, 4, 3), cube seats (steps, 4), dropped, diverged) of the four
    episodes, the masses MASSES, every environment from the same reset key."""
    s = jax.jit(env.reset)(jax.random.PRNGKey(3), params)._replace(mass=jnp.asarray(MASSES))
    step = jax.jit(env.transition)
    r, acts = env.robot, _actions(steps)
    tcp, seat, dropped, diverged = [], [], np.zeros(4, bool), np.zeros(4, bool)
    for k in range(steps):
        s = step(s, acts[k], params)
        p = np.asarray(_tcp(s.data.qpos[:, r.arm_qpos]))
        tcp.append(p)
        seat.append(np.linalg.norm(np.asarray(s.data.qpos[:, r.cube_qpos[:3]]) - p, axis=1))
        dropped |= np.asarray(s.metrics.dropped)
        diverged |= np.asarray(s.metrics.diverged)
    return np.stack(tcp), np.stack(seat), dropped, diverged


@functools.cache
def _paths(interface, engine):
    cfg, params, steps = _case(interface)
    env = E.UR5Env.create(E.EnvConfig(phase="lift", obs="rich", num_envs=4, engine=engine, **cfg))
    return rollout(env, params, steps)


@pytest.mark.parametrize("interface", ["torque", "admittance"])
def test_mjx_and_c_mujoco_agree_from_the_same_start_and_actions(interface):
    c_tcp, c_seat, c_drop, c_div = _paths(interface, "mujoco")
    x_tcp, x_seat, x_drop, x_div = _paths(interface, "mjx")
    # both hold every cube, 1 kg and 4 kg, and really move it
    assert not (c_drop | c_div | x_drop | x_div).any()
    assert c_seat.max() < 0.01 and x_seat.max() < 0.01
    travel = np.linalg.norm(x_tcp[-1] - x_tcp[0], axis=-1)
    assert travel.min() > 0.02, travel
    path = np.linalg.norm(c_tcp - x_tcp, axis=-1)
    assert path.max() < PATH_TOL, f"TCP paths differ by {1e3 * path.max():.3f} mm"
    assert np.abs(c_seat - x_seat).max() < SEAT_TOL


def test_each_world_gets_its_own_cube_mass_as_mjx_does():
    """The C engine's per-world models carry what MJX's with_cube_mass writes (mass,
    inertia, invweight0), and mj_setConst's compile-time constants follow (the cube's mass
    matrix is its mass, not the scene's 1 kg); worlds whose mass did not change are not
    rewritten, those whose mass did are. Catches the mass set without mj_setConst, a model
    shared between worlds, and a world left with the last episode's mass."""
    env = E.UR5Env.create(E.EnvConfig(num_envs=3, engine="mujoco"))
    r = env.robot
    worlds = HostWorlds(r, nthread=1)
    masses = np.array([1.0, 2.5, 4.0])
    models = worlds.models(masses)
    mjx_model = MjxEngine.create(r).model
    b, dof = r.cube_body, r.cube_dof[:3]
    for m, mass in zip(models, masses, strict=True):
        ref = with_cube_mass(r, mjx_model, mass)
        for field in ("body_mass", "body_inertia", "body_invweight0"):
            np.testing.assert_allclose(
                getattr(m, field)[b], np.asarray(getattr(ref, field))[b], rtol=1e-6
            )
        np.testing.assert_allclose(m.dof_M0[dof], mass, rtol=1e-9)
        assert m.stat.meaninertia == r.mj_model.stat.meaninertia  # as MJX's model keeps it
        assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET  # NaN reaches the env
    assert len({id(m) for m in models}) == 3
    again = worlds.models(np.array([1.0, 3.0, 4.0]))
    assert [id(m) for m in again] == [id(m) for m in models]
    assert again[1].body_mass[b] == 3.0 and again[1].dof_M0[dof[0]] == pytest.approx(3.0)


def test_one_call_for_a_sweeps_worlds_equals_a_call_per_member():
    """Under jax.vmap over members (a sweep) the C engine gets every member's worlds in one
    call; the result equals stepping each member alone. Catches the batch axes flattened in
    the wrong order (a member's worlds stepped with another's masses or controls)."""
    env = E.UR5Env.create(E.EnvConfig(num_envs=2, interface="torque", engine="mujoco"))
    eng = MujocoEngine.create(env.robot, nthread=2)
    p = E.EnvParams()
    states = [env.reset(jax.random.PRNGKey(k), p) for k in range(3)]
    mass = jnp.stack([s.mass for s in states]) * jnp.asarray([[1.0], [2.0], [3.0]]) / 2.0
    data = jax.tree.map(lambda *x: jnp.stack(x), *[s.data for s in states])
    ctrl = jnp.broadcast_to(data.ctrl[:, :, None], (3, 2, 20, data.ctrl.shape[-1]))
    ctrl = ctrl.at[..., env.robot.arm_act].add(jnp.linspace(0.0, 5.0, 20)[:, None])

    def run(m, d, c):
        return eng.run(m, d, c)

    together = jax.jit(jax.vmap(jax.vmap(run)))(mass, data, ctrl)
    for i in range(3):
        d_i = jax.tree.map(lambda x, i=i: x[i], data)
        alone = jax.jit(jax.vmap(run))(mass[i], d_i, ctrl[i])
        np.testing.assert_array_equal(together.qpos[i], alone.qpos)
        np.testing.assert_array_equal(together.qvel[i], alone.qvel)
    assert not np.allclose(together.qpos[0], together.qpos[2])  # the members really differ


def test_every_registered_engine_declares_the_contract():
    """Each name of `engines.ENGINES` loads a class that answers to that name, declares how
    many devices one process may give it and has the contract's methods; C MuJoCo's is one
    (its host models are per process), and `programs.devices_for` reads that declaration rather
    than the engine's name. Catches an engine registered under another's name, a class
    without the device rule, and the rule lost for C MuJoCo."""
    from vicjax.env import engines

    assert engines.ENGINES == E.ENGINES and set(engines.ENGINES) == {"mjx", "mujoco"}
    for name in engines.ENGINES:
        cls = engines.engine_class(name)
        assert cls.name == name
        most = cls.devices_per_process
        assert most is None or (isinstance(most, int) and most >= 1)
        for method in ("create", "run", "run_closed"):
            assert callable(getattr(cls, method))
    assert engines.engine_class("mujoco").devices_per_process == 1
    assert engines.engine_class("mjx").devices_per_process is None
    with pytest.raises(ValueError, match="env.engine"):
        engines.engine_class("bullet")
