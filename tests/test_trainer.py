"""The trainer on a fake environment (no MuJoCo): what it writes into the replay across
resets, terminations and time limits, and exactly how many updates it makes.

The fake environment is an `vicjax.env.Environment`, so it also runs the real batched wrapper
(time limit, auto-reset). Each episode draws a random id at reset that its observations carry;
observations also carry the step count t, so a stored transition shows which episode its
successor came from.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fakes import FakeEnv

from vicjax import env as E
from vicjax import judging, programs, rollouts, runner, stats
from vicjax.td3 import TD3Config, TD3Hparams
from vicjax.trainer import Hyper, TrainSpec, make_trainer

T = 4  # episode_steps
B = 2  # environments
ITERS = 12


@pytest.fixture(scope="module")
def trained():
    env_cfg = E.EnvConfig(num_envs=B, episode_steps=T)
    spec = TrainSpec(
        env=env_cfg,
        td3=TD3Config(obs_dim=6, act_dim=3, actor_hidden=(8,), critic_hidden=(8,), policy_delay=2),
        batch_size=4,
        updates_per_iteration=2,
        buffer_size=64,
        warmup_steps=4,  # 2 iterations of 2 environments
        chunk=ITERS,
    )
    progs = programs.Programs(make_trainer(spec, env=FakeEnv(env_cfg)))
    hyper = Hyper(td3=TD3Hparams(), env=E.EnvParams())
    ts = progs.init(jax.random.PRNGKey(0), hyper)
    ts, stats = progs.chunk(ts, hyper)
    return spec, jax.device_get(ts), jax.device_get(stats), progs, hyper


def _replay(ts):
    d = ts.replay.data
    n = int(ts.replay.size)
    return {k: np.asarray(getattr(d, k))[:n] for k in d._fields}


def test_successor_is_the_same_episodes_observation_across_resets(trained):
    """next_obs is where the step got to, never the next episode's reset observation: catches
    a trainer storing the post-reset obs as next_obs (a time limit would then bootstrap from
    an unrelated state)."""
    _, ts, *_ = trained
    r = _replay(ts)
    assert len(r["obs"]) == ITERS * B
    np.testing.assert_array_equal(r["next_obs"][:, 1], r["obs"][:, 1])  # same episode id
    np.testing.assert_array_equal(r["next_obs"][:, 0], r["obs"][:, 0] + 1)  # t -> t + 1
    np.testing.assert_array_equal(r["next_obs"][:, 3:], r["action"])  # the action it took


def test_only_real_terminations_are_terminal_and_time_limits_bootstrap(trained):
    """terminated is 1 exactly where the environment terminated, 0 at every time limit:
    catches every `done` stored as terminal, and a reset that is not a new episode."""
    _, ts, *_ = trained
    r = _replay(ts)
    uid, t_next = r["obs"][:, 1], r["next_obs"][:, 0]
    terminal = (uid < 0.5) & (t_next == 2)
    timeouts = (uid >= 0.5) & (t_next == T)
    assert terminal.any() and timeouts.any()  # the seed gives both kinds of ending
    np.testing.assert_array_equal(r["terminated"] == 1.0, terminal)
    np.testing.assert_array_equal(r["reward"], t_next + 10.0 * uid)
    # per environment (transitions alternate 0, 1, 0, 1, ...): after each end a new episode
    for e in range(B):
        obs, nxt = r["obs"][e::B], r["next_obs"][e::B]
        ended = (terminal | timeouts)[e::B]
        np.testing.assert_array_equal(obs[1:, 0][ended[:-1]], 0.0)  # t restarts at 0
        assert np.all(obs[1:, 1][ended[:-1]] != nxt[:-1, 1][ended[:-1]])  # with a new id
        np.testing.assert_array_equal(obs[1:, 0][~ended[:-1]], nxt[:-1, 0][~ended[:-1]])


def test_update_and_actor_step_counts_are_exact(trained):
    """Warm-up iterations make no update; afterwards exactly updates_per_iteration per
    iteration, one actor update in policy_delay; the logged actor loss is averaged over
    actor updates only. Catches an off-by-one warm-up, updates while the replay is smaller
    than a batch, and actor_loss divided by all updates (1/policy_delay of the truth)."""
    spec, ts, stats, *_ = trained
    warm = spec.warmup_iterations
    assert warm == 2
    updates = (ITERS - warm) * spec.updates_per_iteration
    assert int(ts.td3.step) == updates
    assert float(stats.learner.updates) == updates
    assert float(stats.learner.actor_updates) == updates // spec.td3.policy_delay
    row = runner.summarise(stats)
    assert row["actor_loss"] == pytest.approx(
        float(stats.learner.actor_loss) / float(stats.learner.actor_updates)
    )
    # the episodes the chunk counted: every termination and every time limit, once
    r = _replay(ts)
    uid, t_next = r["obs"][:, 1], r["next_obs"][:, 0]
    ends = ((uid < 0.5) & (t_next == 2)) | ((uid >= 0.5) & (t_next == T))
    assert float(stats.episodes.episodes) == ends.sum()
    assert float(stats.episodes.successes) == r["terminated"].sum()


def test_auto_reset_wrapper_truncates_and_resets():
    """The batched wrapper alone: a step reaching episode_steps is truncated (not
    terminated), the returned state is the next episode's first, and final_obs/metrics
    describe the step taken. Catches the time limit applied inside step_env or lost."""
    env = FakeEnv(E.EnvConfig(num_envs=B, episode_steps=T))
    p = E.EnvParams()
    s = env.reset(jax.random.PRNGKey(1), p)
    s = s._replace(uid=jnp.full((B,), 0.75), t=jnp.full((B,), T - 1, jnp.int32))
    nxt = env.step(s, jnp.zeros((B, 3)), p)
    assert np.all(nxt.truncated) and not np.any(nxt.terminated) and np.all(nxt.metrics.done)
    np.testing.assert_array_equal(nxt.t, 0)
    np.testing.assert_array_equal(nxt.final_obs[:, 0], T)
    assert not np.any(nxt.uid == s.uid)
    # step_env alone has no time limit: it counts on
    one = env.transition(s, jnp.zeros((B, 3)), p)
    np.testing.assert_array_equal(one.t, T)
    assert not np.any(one.truncated)


def test_time_limit_terminates_when_the_observation_carries_time():
    """With the time in the observation (obs = "rich") the time limit is part of the task: the
    wrapper reports it as a termination (no bootstrap), and a time-free observation as a
    truncation. Catches the critic bootstrapping from t/T = 1, a state it never trains on
    (Pardo et al. 2018), and the rule applied to the wrong observation."""
    for obs, terminal in (("rich", True), ("thesis", False)):
        env = FakeEnv(E.EnvConfig(num_envs=B, episode_steps=T, obs=obs))
        p = E.EnvParams()
        s = env.reset(jax.random.PRNGKey(1), p)
        s = s._replace(uid=jnp.full((B,), 0.75), t=jnp.full((B,), T - 1, jnp.int32))
        nxt = env.step(s, jnp.zeros((B, 3)), p)
        assert np.all(nxt.terminated == terminal) and np.all(nxt.truncated == (not terminal))
        assert np.all(nxt.metrics.done)
        mid = env.step(s._replace(t=jnp.zeros((B,), jnp.int32)), jnp.zeros((B, 3)), p)
        assert not np.any(mid.terminated | mid.truncated)


def test_every_evaluation_policy_sees_the_same_episodes(trained):
    """Learned, constant and random policies evaluated with one key meet the same episodes
    (here: the same episode ids); the constant policy acts its constant, the random one
    differs from it. Catches baselines compared on other episodes than the learned policy."""
    *_, progs, hyper = trained
    actor = jax.device_get(trained[1]).td3.actor
    key = jax.random.PRNGKey(3)
    evs = {
        kind: jax.device_get(progs.evaluate(actor, key, hyper, rollouts.policy(progs, kind, a)))
        for kind, a in ((0, None), (1, [0.5, -0.5, 0.25]), (2, None))
    }
    uid = [np.asarray(ev.start.qpos[:, 1]) for ev in evs.values()]
    np.testing.assert_array_equal(uid[0], uid[1])
    np.testing.assert_array_equal(uid[0], uid[2])
    np.testing.assert_allclose(evs[1].frames.stiffness[0], [[0.5, -0.5, 0.25]] * B)
    assert not np.allclose(evs[2].frames.stiffness[0], evs[1].frames.stiffness[0])


def test_learning_gain_is_the_paired_difference_with_its_interval(trained):
    """judging.baselines: the best constant is the best of the grid on the same episodes, and
    the learning gain is the mean paired difference with a 1.96 sd / sqrt(n) interval.
    Catches a gain against the worst constant, an unpaired interval, or a grid of one."""
    *_, progs, hyper = trained
    actor = jax.device_get(trained[1]).td3.actor
    key = jax.random.PRNGKey(4)
    b = judging.baselines(progs, actor, hyper, key, 8, grid=2)
    assert b["episodes"] == 8 and b["best_constant"]["grid_per_axis"] == 2
    # the fake environment's outcome does not depend on the action: every constant ties,
    # the first of the grid is kept, and the gain is exactly zero with a zero-width interval
    assert b["best_constant"]["action"] == [-1.0, -1.0, -1.0]
    for k in ("success", "held", "reward"):
        assert b["learning_gain"][k]["mean"] == pytest.approx(0.0)
        lo, hi = b["learning_gain"][k]["ci95"]
        assert lo == pytest.approx(0.0) and hi == pytest.approx(0.0)
    assert b["learned"]["success"] == b["random"]["success"] == b["best_constant"]["success"]
    a = np.array([1.0, 0.0, 1.0, 1.0])
    g = stats.paired_gain(a, np.array([0.0, 0.0, 1.0, 0.0]))
    d = np.array([1.0, 0.0, 0.0, 1.0])
    half = 1.96 * d.std(ddof=1) / 2.0
    assert g["mean"] == pytest.approx(0.5) and g["ci95"] == pytest.approx([0.5 - half, 0.5 + half])
    assert judging._lexi_greater(np.array([[0.5], [0.1]]), np.array([[0.5], [0.0]]))[0]
    assert not judging._lexi_greater(np.array([[0.4], [0.9]]), np.array([[0.5], [0.0]]))[0]
