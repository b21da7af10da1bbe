"""Batched environments on a CPU: tiny batches, few substeps, properties rather than learning.

Physics facts that need no MJX are tested on the C MuJoCo engine (`env.engine = "mujoco"`),
whose programs compile in seconds; that MJX steps the same worlds alike is
tests/test_engines.py's job."""

import dataclasses
import functools
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import dynamics as dyn
from vicjax import env as E

ROOT = Path(__file__).resolve().parents[1]
N = 4

# one worker compiles this module's programs once (pytest-xdist --dist loadgroup)
pytestmark = pytest.mark.xdist_group("env")


@functools.cache
def _env(phase="lift", interface="admittance", obs="rich", control_dt=0.04, engine="mujoco"):
    cfg = E.EnvConfig(
        phase=phase, interface=interface, obs=obs, num_envs=N, control_dt=control_dt, engine=engine
    )
    env = E.UR5Env.create(cfg)
    return env, jax.jit(env.reset), jax.jit(env.step)


def _params(env, **kw):
    law = dyn.LawParams(k_low=0.0, k_high=1200.0, xi=0.05)
    thesis = {"approach": dict(success_dist=0.025, axis_tol=0.005), "lift": {}}[env.cfg.phase]
    return E.EnvParams(law=law, **{**thesis, **kw})


def test_shapes_dtypes_and_key_determinism():
    env, reset, step = _env()
    p = _params(env)
    s0 = reset(jax.random.PRNGKey(0), p)
    assert s0.obs.shape == (N, 13) and s0.obs.dtype == jnp.float32
    assert s0.goal.shape == (N, 3) and s0.mass.shape == (N,)
    assert s0.terminated.dtype == jnp.bool_ and s0.t.dtype == jnp.int32
    a = jnp.full((N, 3), 0.3, jnp.float32)  # strong-typed like the others: one step program
    s1 = step(s0, a, p)
    again = step(reset(jax.random.PRNGKey(0), p), a, p)
    jax.tree.map(np.testing.assert_array_equal, s1, again)
    other = step(reset(jax.random.PRNGKey(1), p), a, p)
    assert not np.allclose(s1.obs, other.obs)
    assert not np.allclose(s1.mass, other.mass)
    assert s1.final_obs.shape == s1.obs.shape and s1.reward.shape == (N,)
    for leaf in jax.tree.leaves(s1.metrics):
        assert leaf.shape[0] == N
    # the rich observation carries the previous action and the time fraction
    np.testing.assert_allclose(s1.obs[:, 9:12], 0.3, atol=1e-6)
    np.testing.assert_allclose(s1.obs[:, 12], 1 / 50, atol=1e-6)
    # the agent never sees the mass: the observation is the same for two masses
    heavy = reset(jax.random.PRNGKey(0), p._replace(mass_low=3.9, mass_high=3.9))
    light = reset(jax.random.PRNGKey(0), p._replace(mass_low=1.1, mass_high=1.1))
    np.testing.assert_array_equal(heavy.obs, light.obs)


def test_masses_in_range_and_resampled_at_every_reset():
    env, reset, _ = _env()
    p = _params(env, mass_low=1.5, mass_high=2.5)
    masses = np.concatenate([np.asarray(reset(jax.random.PRNGKey(k), p).mass) for k in range(8)])
    assert masses.min() >= 1.5 and masses.max() <= 2.5
    assert len(np.unique(masses)) == masses.size


def test_reward_formula_at_constructed_states():
    p = E.EnvParams(axis_tol=0.01)
    far = jnp.array([0.3, -0.4, 0.0])
    np.testing.assert_allclose(E.thesis_reward(far, False, p), -50.0, rtol=1e-6)
    near = jnp.array([0.005, 0.02, 0.01])  # x within tolerance, y not
    d = float(np.linalg.norm(near))
    np.testing.assert_allclose(E.thesis_reward(near, True, p), -100 * d + 2000 + 200, rtol=1e-6)
    both = jnp.array([0.001, -0.002, 0.02])
    d = float(np.linalg.norm(both))
    np.testing.assert_allclose(E.thesis_reward(both, True, p), -100 * d + 2400, rtol=1e-6)
    np.testing.assert_allclose(E.thesis_reward(both, False, p), -100 * d, rtol=1e-6)


def test_success_terminates_and_step_50_truncates():
    env, reset, step = _env()
    p = _params(env)
    s = reset(jax.random.PRNGKey(2), p)
    # goal = where the TCP already is: the first step succeeds (lift: cube held, within 35 mm)
    tcp = jax.vmap(lambda q: E.kinematics.tcp_pose(q)[0])(s.data.qpos[:, env.robot.arm_qpos])
    at_goal = s._replace(goal=tcp)
    nxt = step(at_goal, jnp.ones((N, 3)), p)
    assert np.all(nxt.metrics.success) and np.all(nxt.terminated) and not np.any(nxt.truncated)
    assert np.all(nxt.reward > 1900)
    assert np.all(nxt.t == 0)  # reset inside step
    np.testing.assert_array_equal(nxt.metrics.episode_length, 1)
    # one step before the limit, far from a goal: the rich observation carries the time, so
    # the limit is part of the task: a termination, not a truncation (the wrapper's choice
    # for a time-free observation is tested on the fake environment, test_trainer.py)
    late = s._replace(t=jnp.full((N,), 49, jnp.int32))
    nxt = step(late, jnp.ones((N, 3)), p)
    assert np.all(nxt.terminated) and not np.any(nxt.truncated)
    assert np.all(nxt.t == 0) and np.all(nxt.metrics.episode_length == 50)
    assert not np.allclose(nxt.final_obs, nxt.obs)  # obs is the new episode's, final_obs the last
    # a mid-episode step neither terminates nor truncates and keeps counting
    mid = step(s, jnp.ones((N, 3)), p)
    assert np.all(mid.t == 1) and not np.any(mid.truncated)
    np.testing.assert_array_equal(mid.final_obs, mid.obs)


def test_held_success_needs_the_last_steps_within_the_radius():
    """With end_on_success off the episode runs on: the thesis's bonus is paid once, at the
    first arrival; "held" comes only after hold_steps steps within the radius and is lost
    when the TCP leaves it. Catches the bonus paid every step, held equal to the thesis's
    success, and episode accumulators leaking into the next episode after a reset."""
    env, reset, step = _env()
    p = _params(env, end_on_success=False, hold_steps=3, success_dist=0.05)
    s = reset(jax.random.PRNGKey(2), p)
    tcp = jax.vmap(lambda q: E.kinematics.tcp_pose(q)[0])(s.data.qpos[:, env.robot.arm_qpos])
    s = s._replace(goal=tcp)
    rewards, held = [], []
    for _ in range(4):
        s = step(s, jnp.ones((N, 3)), p)
        assert np.all(s.metrics.success) and not np.any(s.terminated)
        rewards.append(np.asarray(s.reward))
        held.append(np.asarray(s.metrics.held))
    assert np.all(rewards[0] > 1900) and np.all(np.stack(rewards[1:]) < 0)
    assert not np.any(held[0] | held[1]) and np.all(held[2]) and np.all(held[3])
    np.testing.assert_array_equal(s.metrics.settle_steps, 0)
    # the goal jumps 0.3 m away: no longer held; the thesis's success stays (it passed)
    away = step(s._replace(goal=s.goal.at[:, 2].add(0.3)), jnp.ones((N, 3)), p)
    assert np.all(away.metrics.success) and not np.any(away.metrics.held)
    np.testing.assert_array_equal(away.metrics.settle_steps, 5)
    # a time limit ends it; the next episode starts with nothing reached
    late = step(s._replace(t=jnp.full((N,), 49, jnp.int32)), jnp.ones((N, 3)), p)
    assert np.all(late.terminated) and np.all(late.metrics.held)  # time observed: terminal
    assert not np.any(late.reached) and np.all(late.streak == 0)


def test_an_evaluation_runs_a_thesis_episode_on_past_its_arrival_to_judge_held():
    """The thesis's episode ends at its first arrival, so at its own end the held success
    (hold_steps within the radius) is never true. An evaluation rollout (`first_episodes`)
    must run it on to the time limit: held read there, the thesis's success, return and
    length at the arrival, the per-step record and `live` the episode's own. Catches held
    read at the arrival (always 0: the thesis studies' held column was), the return summed
    over the run-on steps, and run_on missing from the UR5 environment."""
    from vicjax.trainer import first_episodes

    cfg = E.EnvConfig(
        phase="lift", interface="torque", num_envs=2, control_dt=0.04, episode_steps=6,
        engine="mujoco",
    )  # fmt: skip
    env = E.UR5Env.create(cfg)
    law = dyn.LawParams(k_low=0.0, k_high=1800.0, xi=0.2)
    p = E.EnvParams(law=law, mass_low=1.0, mass_high=1.0, success_dist=0.05, hold_steps=3)
    assert bool(p.end_on_success)  # the thesis's episode

    def run(key):
        s = env.reset(key, p)
        tcp = jax.vmap(lambda q: E.kinematics.tcp_pose(q)[0])(s.data.qpos[:, env.robot.arm_qpos])
        s = s._replace(goal=tcp)  # at the goal: the first step arrives
        ep = first_episodes(env, lambda o, k: jnp.ones((2, 3)), s, p, lambda s, a, n: n.t)
        return ep

    ep = jax.jit(run)(jax.random.PRNGKey(3))
    assert np.all(ep.end.success) and np.all(ep.end.done)
    np.testing.assert_array_equal(ep.end.episode_length, 1)  # the episode ended at arrival
    assert np.all(ep.end.episode_return > 1900)  # its return: the bonus, no run-on steps
    assert np.all(ep.end.held)  # and it stayed: still within 5 cm for the last 3 of 6 steps
    np.testing.assert_array_equal(ep.end.settle_steps, 0)
    np.testing.assert_array_equal(ep.live[:, 0], [True, False, False, False, False, False])
    np.testing.assert_array_equal(ep.record[:, 0], np.arange(1, 7))  # the run on was stepped


def test_opening_the_gripper_during_a_lift_drops_the_cube():
    env, reset, step = _env()
    p = _params(env)
    s = reset(jax.random.PRNGKey(3), p)
    r = env.robot
    goal = s.goal.at[:, 2].set(0.3)
    s = s._replace(
        goal=goal, data=s.data._replace(ctrl=s.data.ctrl.at[:, r.finger_act].set(r.finger_open))
    )
    dropped = np.zeros(N, bool)
    for _ in range(8):
        s = step(s, jnp.ones((N, 3)), p)
        dropped |= np.asarray(s.metrics.dropped)
        assert not np.any(s.metrics.success)
    assert dropped.all()


def test_non_finite_state_diverges_resets_and_stays_finite():
    env, reset, step = _env()
    p = _params(env)
    s = reset(jax.random.PRNGKey(4), p)
    bad = s._replace(data=s.data._replace(qvel=s.data.qvel.at[0, 0].set(jnp.nan)))
    nxt = step(bad, jnp.zeros((N, 3)), p)
    assert bool(nxt.metrics.diverged[0]) and bool(nxt.terminated[0])
    assert not np.any(np.asarray(nxt.metrics.diverged[1:]))
    assert int(nxt.t[0]) == 0
    for leaf in jax.tree.leaves((nxt.obs, nxt.final_obs, nxt.reward, nxt.metrics)):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64)))
    assert np.all(np.isfinite(nxt.data.qpos)) and np.all(np.isfinite(nxt.data.qvel))


def test_heavier_cube_ends_lower_in_the_torque_interface():
    env, reset, step = _env(interface="torque", control_dt=0.1)
    law = dyn.LawParams(k_low=0.0, k_high=800.0, xi=0.1)
    p = E.EnvParams(law=law)
    key = jax.random.PRNGKey(5)
    ends = {}
    for m in (1.0, 4.0):
        s = reset(key, p._replace(mass_low=m, mass_high=m))
        for _ in range(5):
            s = step(s, jnp.ones((N, 3)), p._replace(mass_low=m, mass_high=m))
            assert not np.any(s.metrics.dropped | s.metrics.diverged)
        ends[m] = np.asarray(s.metrics.dist)  # |goal - p| per axis; same goals for both
    # below the goal the whole time: a larger z distance means a lower TCP
    assert np.all(ends[4.0][:, 2] > ends[1.0][:, 2] + 0.01)


def test_approach_phase_goal_is_the_cube():
    """The approach starts with the gripper open above the table and the cube's grasp point
    as its goal (stepping the approach is covered by the pick test, which runs whole approach
    episodes: one program fewer to compile here)."""
    env, reset, _ = _env(phase="approach", control_dt=0.1)
    p = _params(env)
    s = reset(jax.random.PRNGKey(6), p)
    cube = s.data.qpos[:, env.robot.cube_qpos[:3]]
    np.testing.assert_allclose(s.goal, cube, atol=1e-6)
    assert np.all(s.data.qpos[:, env.robot.finger_qpos] > 0.04)  # gripper open
    tcp = jax.vmap(lambda q: E.kinematics.tcp_pose(q)[0])(s.data.qpos[:, env.robot.arm_qpos])
    assert np.all(np.asarray(tcp[:, 2]) >= E.UPPER_LOW[2] - 1e-3)  # above the table


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(phase="place"), "env.phase"),
        (dict(interface="velocity"), "env.interface"),
        (dict(obs="pixels"), "env.obs"),
        (dict(goal="anywhere"), "env.goal"),
        (dict(control_dt=0.2005), "env.control_dt"),
        (dict(task="stack"), "env.task"),
        (dict(phase="approach", task="precision"), "env.phase"),
        (dict(engine="bullet"), "env.engine"),
    ],
)
def test_bad_config_names_the_field(kwargs, field):
    """Catches an environment built from names it does not know (create checks them: the
    task and the engine by their registries), a task on a phase it has no start for, or a
    control period that is not whole physics steps."""
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        E.UR5Env.create(E.EnvConfig(**kwargs))


@pytest.mark.parametrize("lo, hi", [(2.0, 1.0), (0.0, 1.0), (1.0, 6.0), (-1.0, 2.0)])
def test_bad_mass_range_names_the_field(lo, hi):
    with pytest.raises(ValueError, match=r"env\.mass_range"):
        E.check_mass_range(lo, hi)


def test_task_and_interface_are_chosen_at_creation():
    """The strategies are picked once: catches a phase or interface name read in step."""
    env, _, _ = _env()
    assert isinstance(env.task, E.LiftTask) and isinstance(env.interface, E.AdmittanceInterface)
    torque, _, _ = _env(interface="torque", control_dt=0.1)
    assert isinstance(torque.interface, E.TorqueInterface)
    approach, _, _ = _env(phase="approach", control_dt=0.1)
    assert isinstance(approach.task, E.ApproachTask)


def test_thesis_observation_is_position_and_goal():
    assert E.EnvConfig(obs="thesis", num_envs=N).obs_dim == 6
    env, reset, _ = _env()
    s = reset(jax.random.PRNGKey(0), _params(env))
    # the rich observation starts with the thesis's: [p, x_d] scaled over the workspace
    lo, hi = np.array(E.WORKSPACE_LOW), np.array(E.WORKSPACE_HIGH)
    np.testing.assert_allclose(
        s.obs[:, 3:6], 2 * (np.asarray(s.goal) - lo) / (hi - lo) - 1, atol=1e-6
    )
    assert np.all(np.abs(s.obs[:, :6]) <= 1.0 + 1e-6)


def test_error_observation_is_the_goal_error_in_centimetres():
    """rich_error = rich + (x_d - p) in cm, clipped to +-5: catches a flipped sign, the error
    in metres (too small to read, the cause it exists for), a missing clip, or the rich part
    changed."""
    env, reset, _ = _env()
    s = reset(jax.random.PRNGKey(0), _params(env))
    err_env = E.UR5Env.create(dataclasses.replace(env.cfg, obs="rich_error"))
    assert err_env.cfg.obs_dim == 16 and err_env.cfg.time_observed
    d0 = jax.tree.map(lambda x: x[0], s.data)
    p = np.asarray(env.tcp(d0)[0])
    goal = jnp.asarray(p + np.array([0.003, -0.02, 0.3]), jnp.float32)
    a, t = jnp.full((3,), 0.2), jnp.int32(7)
    rich = np.asarray(env.observe(d0, goal, a, t))
    obs = np.asarray(err_env.observe(d0, goal, a, t))
    np.testing.assert_allclose(obs[:13], rich, atol=1e-7)
    np.testing.assert_allclose(obs[13:], [0.3, -2.0, 5.0], atol=1e-4)
    # the time a schedule reads (compare's open-loop baselines): catches the wrong entry
    steps = env.cfg.episode_steps
    for o, mode in ((rich, "rich"), (obs, "rich_error")):
        assert float(E.UR5Env.obs_fraction(o, mode)) == pytest.approx(7 / steps)
    with pytest.raises(ValueError, match="no time"):
        E.UR5Env.obs_fraction(obs[:6], "thesis")


def test_core_never_imports_flax_optax_brax():
    """Tracing a whole environment step and training chunk (every code path MJX takes, lazy
    imports included) imports none of flax, optax or brax."""
    code = (
        "import sys, jax, jax.numpy as jnp\n"
        "from vicjax import config, env as E, programs, rollouts\n"
        "from vicjax.trainer import Policy\n"
        "cfg = config.load('experiments/smoke.toml')\n"
        "progs = programs.for_run(cfg.spec())\n"
        "ts = jax.eval_shape(progs.init, jax.random.PRNGKey(0), cfg.hyper())\n"
        "jax.eval_shape(progs.chunk, ts, cfg.hyper())\n"
        "pol = rollouts.policy(progs, Policy.LEARNED)\n"
        "jax.eval_shape(progs.evaluate, ts.td3.actor, jax.random.PRNGKey(0), cfg.hyper(), pol)\n"
        "bad = [m for m in ('flax', 'optax', 'brax') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
