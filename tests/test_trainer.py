"""The trainer on a fake environment (no MuJoCo): what it writes into the replay across
resets, terminations and time limits, and exactly how many updates it makes.

The fake environment is an `vicjax.env.Environment`, so it also runs the real batched wrapper
(time limit, auto-reset). Each episode draws a random id at reset that its observations carry;
observations also carry the step count t, so a stored transition shows which episode its
successor came from.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import env as E
from vicjax import runner
from vicjax.td3 import TD3Config, TD3Hparams
from vicjax.trainer import Hyper, TrainSpec, make_trainer

T = 4  # episode_steps
B = 2  # environments
ITERS = 12


class FakeState(NamedTuple):
    key: jax.Array
    uid: jax.Array  # the episode's random id in [0, 1)
    t: jax.Array
    ret: jax.Array
    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_obs: jax.Array
    metrics: E.StepMetrics


class FakeEnv(E.Environment):
    """Episodes with uid < 0.5 terminate (succeed) at their 2nd step; the others only ever
    reach the time limit. obs = [t, uid, 0, previous action]; reward = t + 10 uid."""

    def __init__(self, cfg):
        self.cfg = cfg

    @staticmethod
    def _obs(uid, t, action):
        return jnp.concatenate([jnp.stack([t.astype(jnp.float32), uid, 0.0 * uid]), action])

    def reset_env(self, key, params):
        k_uid, k_next = jax.random.split(key)
        uid = jax.random.uniform(k_uid)
        z, f, t0 = jnp.zeros((), jnp.float32), jnp.zeros((), bool), jnp.zeros((), jnp.int32)
        obs = self._obs(uid, t0, jnp.zeros(3))
        m = E.StepMetrics(f, jnp.zeros(3), f, f, jnp.float32(1.5), f, z, t0)
        return FakeState(k_next, uid, t0, z, obs, z, f, f, obs, m)

    def step_env(self, state, action, params):
        t = state.t + 1
        reward = t.astype(jnp.float32) + 10.0 * state.uid
        terminated = (state.uid < 0.5) & (t == 2)
        obs = self._obs(state.uid, t, action)
        ret = state.ret + reward
        f = jnp.zeros((), bool)
        m = E.StepMetrics(terminated, jnp.zeros(3), f, f, jnp.float32(1.5), terminated, ret, t)
        return state._replace(
            t=t, ret=ret, obs=obs, reward=reward, terminated=terminated, final_obs=obs, metrics=m
        )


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
    progs = runner.Programs(make_trainer(spec, env=FakeEnv(env_cfg)))
    hyper = Hyper(td3=TD3Hparams(), env=E.EnvParams())
    ts = progs.init(jax.random.PRNGKey(0), hyper)
    ts, stats = progs.chunk(ts, hyper)
    return spec, jax.device_get(ts), jax.device_get(stats)


def _replay(ts):
    d = ts.replay.data
    n = int(ts.replay.size)
    return {k: np.asarray(getattr(d, k))[:n] for k in d._fields}


def test_successor_is_the_same_episodes_observation_across_resets(trained):
    """next_obs is where the step got to, never the next episode's reset observation: catches
    a trainer storing the post-reset obs as next_obs (a time limit would then bootstrap from
    an unrelated state)."""
    _, ts, _ = trained
    r = _replay(ts)
    assert len(r["obs"]) == ITERS * B
    np.testing.assert_array_equal(r["next_obs"][:, 1], r["obs"][:, 1])  # same episode id
    np.testing.assert_array_equal(r["next_obs"][:, 0], r["obs"][:, 0] + 1)  # t -> t + 1
    np.testing.assert_array_equal(r["next_obs"][:, 3:], r["action"])  # the action it took


def test_only_real_terminations_are_terminal_and_time_limits_bootstrap(trained):
    """terminated is 1 exactly where the environment terminated, 0 at every time limit:
    catches every `done` stored as terminal, and a reset that is not a new episode."""
    _, ts, _ = trained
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
    spec, ts, stats = trained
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
