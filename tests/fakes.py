"""A fake environment for tests of the trainer, the runner and sharding without MuJoCo.

It is a `vicjax.env.Environment` (so the real batched wrapper adds the time limit and the
auto-reset). Each episode draws a random id in [0, 1) at reset, which its observations carry
with the step count t: a stored transition shows which episode its successor came from.
Episodes with id < 0.5 terminate (succeed) at their 2nd step; the others only ever reach
the time limit. obs = [t, id, 0, previous action]; reward = t + 10 id.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from vicjax import env as E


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
    goal: jax.Array
    mass: jax.Array


class FakeEnv(E.Environment):
    """Episodes with uid < 0.5 terminate (succeed) at their 2nd step; the others only ever
    reach the time limit. obs = [t, uid, 0, previous action]; reward = t + 10 uid."""

    def __init__(self, cfg):
        self.cfg = cfg

    def _obs(self, uid, t, action):
        obs = jnp.concatenate([jnp.stack([t.astype(jnp.float32), uid, 0.0 * uid]), action])
        return jnp.pad(obs, (0, self.cfg.obs_dim - obs.shape[0]))  # any config's obs size

    def reset_env(self, key, params):
        k_uid, k_next = jax.random.split(key)
        uid = jax.random.uniform(k_uid)
        z, f, t0 = jnp.zeros((), jnp.float32), jnp.zeros((), bool), jnp.zeros((), jnp.int32)
        obs = self._obs(uid, t0, jnp.zeros(3))
        m = E.StepMetrics(f, jnp.zeros(3), f, f, jnp.float32(1.5), f, z, t0)
        return FakeState(k_next, uid, t0, z, obs, z, f, f, obs, m, jnp.zeros(3), jnp.float32(1.5))

    def frames(self, state, action, params):
        n = state.t.shape[0]
        return E.Frame(jnp.zeros((n, 3)), state.metrics.dist, action, state.obs)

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


class MassFakeEnv(FakeEnv):
    """FakeEnv whose episodes draw a mass in params' mass range and whose reward knows the
    best constant action per mass: per step -|a_z - z*(m)| - 0.1 (|a_x| + |a_y|), with
    z*(m) = (m - 2.5) / 1.5 (-1 at 1 kg, +1 at 4 kg); the fixed controller acts as action
    0. held: |a_z - z*(m)| < 0.3 at the last step. For the comparison's tests: the best
    constant over 1-4 kg is (0, 0, 0), the oracle per mass is (0, 0, z*(m))."""

    def reset_env(self, key, params):
        k_mass, k = jax.random.split(key)
        s = super().reset_env(k, params)
        mass = jax.random.uniform(k_mass, (), jnp.float32, params.mass_low, params.mass_high)
        return s._replace(mass=mass, metrics=s.metrics._replace(mass=mass))

    def step_env(self, state, action, params):
        s = super().step_env(state, action, params)
        fixed = params.controller == 1  # dynamics.CONTROLLERS.index("fixed")
        a = jnp.where(fixed, jnp.zeros_like(action), action)
        miss = jnp.abs(a[2] - (state.mass - 2.5) / 1.5)
        reward = -miss - 0.1 * (jnp.abs(a[0]) + jnp.abs(a[1]))
        ret = state.ret + reward
        m = s.metrics._replace(mass=state.mass, episode_return=ret, held=miss < 0.3)
        return s._replace(reward=reward, ret=ret, metrics=m, terminated=jnp.zeros((), bool))


class TimedMassFakeEnv(MassFakeEnv):
    """MassFakeEnv whose best z action also depends on the time: z*(m) + 0.5 in the first half
    of the episode and z*(m) - 0.5 in the second, and whose observation carries the elapsed
    fraction where the UR5's rich observations do (entry 12). The best constant over 1-4 kg is
    (0, 0, 0); the best two-segment schedule is z = +0.5 then -0.5 (x, y at 0); a per-mass
    oracle moves z by z*(m)."""

    def _timed(self, s, t):
        frac = t.astype(jnp.float32) / self.cfg.episode_steps
        return s._replace(obs=s.obs.at[12].set(frac), final_obs=s.final_obs.at[12].set(frac))

    def reset_env(self, key, params):
        s = super().reset_env(key, params)
        return self._timed(s, s.t)

    def step_env(self, state, action, params):
        s = super().step_env(state, action, params)
        early = state.t < self.cfg.episode_steps // 2
        target = (state.mass - 2.5) / 1.5 + jnp.where(early, 0.5, -0.5)
        reward = -jnp.abs(action[2] - target) - 0.1 * (jnp.abs(action[0]) + jnp.abs(action[1]))
        ret = state.ret + reward
        m = s.metrics._replace(episode_return=ret)
        return self._timed(s._replace(reward=reward, ret=ret, metrics=m), s.t)
