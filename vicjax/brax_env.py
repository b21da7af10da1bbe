"""Brax adapter (extra `brax`): vicjax's environments as `brax.envs.Env`, so Brax's own
trainers (PPO, SAC, ...) run on them unchanged.

Registered names: `vicjax_lift` and `vicjax_approach`. Keyword arguments are EnvConfig fields
(phase and num_envs excepted) plus `params=EnvParams(...)`.

Each Brax env is ONE vicjax environment and wraps the pure transition `UR5Env.step_env`, so
Brax's wrappers (`brax.envs.training.wrap`, used by its trainers) own everything around it:

- Time limit: the adapter applies none. `EpisodeWrapper(episode_length=...)` does, and sets
  `info["truncation"] = 1` (with `done = 1`) at the limit unless the step also terminated.
  Pass the env's own length, `episode_length=env.episode_steps`, to train on vicjax's episodes.
- `done` is vicjax's `terminated` alone (success, dropped, diverged): no bootstrap there.
- Auto-reset: `AutoResetWrapper` puts each slot back to the state and observation its
  `reset` returned. A slot therefore starts every episode from the same cube position, start
  pose and goal (Brax's usual behaviour; they are observed, so they cannot change without the
  first observation lying). The cube mass is never observed, so it is redrawn here instead:
  at the first step of every episode (the vicjax state's `t == 0`) from a per-slot PRNG key
  kept in `info["mass_key"]`, which AutoResetWrapper leaves alone, so it keeps advancing
  across episodes and every episode of every slot gets a fresh mass in
  [params.mass_low, params.mass_high]. `metrics["mass"]` reports the mass each step ran with.

Only this module imports brax: the core of vicjax never does. Importing it restores
`jax.device_put_replicated`, which Brax 0.14's trainers call and current jax has removed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import envs as brax_envs
from brax.envs.base import State

from vicjax import env as vic_env

MASS_KEY = "mass_key"  # info entry: the slot's PRNG key for the next episode's mass


def _device_put_replicated(x, devices):
    """What jax.device_put_replicated did: x stacked once per device along a new leading axis,
    that axis sharded over `devices` (Brax 0.14's trainers still call it; jax removed it)."""
    devices = list(devices)
    mesh = jax.sharding.Mesh(devices, ("d",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("d"))

    def put(a):
        a = jnp.asarray(a)
        return jax.device_put(jnp.broadcast_to(a[None], (len(devices), *a.shape)), sharding)

    return jax.tree.map(put, x)


try:  # jax >= 0.10 raises AttributeError on the removed name; restore it for Brax only
    jax.device_put_replicated  # noqa: B018
except AttributeError:
    jax.device_put_replicated = _device_put_replicated


class VicjaxEnv(brax_envs.Env):
    """One vicjax environment behind Brax's `reset(rng)` / `step(state, action)` interface:
    `step` is `UR5Env.step_env` (no time limit, no reset) plus the per-episode mass draw."""

    def __init__(self, phase: str = "lift", params: vic_env.EnvParams | None = None, **config):
        if "num_envs" in config:
            raise TypeError("num_envs is Brax's to choose (its wrappers batch the env)")
        cfg = vic_env.EnvConfig(phase=phase, num_envs=1, **config)
        self._env = vic_env.UR5Env.create(cfg)
        self._params = params if params is not None else self._env.default_params()
        vic_env.check_mass_range(float(self._params.mass_low), float(self._params.mass_high))

    @property
    def config(self) -> vic_env.EnvConfig:
        return self._env.cfg

    @property
    def params(self) -> vic_env.EnvParams:
        return self._params

    @property
    def episode_steps(self) -> int:
        """vicjax's episode length; pass it as Brax's `episode_length` (the adapter itself
        never ends an episode on time)."""
        return self._env.cfg.episode_steps

    def reset(self, rng: jax.Array) -> State:
        k_env, k_mass = jax.random.split(rng)
        s = self._env.reset_env(k_env, self._params)
        return self._wrap(s, {MASS_KEY: k_mass})

    def step(self, state: State, action: jax.Array) -> State:
        s = state.pipeline_state
        key, k_draw = jax.random.split(state.info[MASS_KEY])
        # First step of an episode (t == 0: fresh from reset, or put back by AutoResetWrapper):
        # a new mass. Nothing observed depends on it, so the observation the policy acted on
        # (AutoResetWrapper's first_obs) stays true.
        p = self._params
        fresh = jax.random.uniform(k_draw, (), s.mass.dtype, minval=p.mass_low, maxval=p.mass_high)
        s = s._replace(mass=jnp.where(s.t == 0, fresh, s.mass))
        s = self._env.step_env(s, action, p)
        return self._wrap(s, {**state.info, MASS_KEY: key})

    def _wrap(self, s: vic_env.EnvState, info: dict) -> State:
        m = s.metrics
        metrics = {
            "success": m.success.astype(jnp.float32),
            "dropped": m.dropped.astype(jnp.float32),
            "diverged": m.diverged.astype(jnp.float32),
            "dist_x": m.dist[0],
            "dist_y": m.dist[1],
            "dist_z": m.dist[2],
            "mass": m.mass,
        }
        return State(
            pipeline_state=s,
            obs=s.obs,
            reward=s.reward,
            done=s.terminated.astype(jnp.float32),  # termination only; Brax owns truncation
            metrics=metrics,
            info=info,
        )

    @property
    def observation_size(self) -> int:
        return self._env.cfg.obs_dim

    @property
    def action_size(self) -> int:
        return self._env.cfg.act_dim

    @property
    def backend(self) -> str:
        return self._env.cfg.engine  # "mjx", or "mujoco" (C MuJoCo on the CPU)


def _factory(phase: str):
    def make(**kwargs) -> VicjaxEnv:
        return VicjaxEnv(phase=phase, **kwargs)

    make.__name__ = f"vicjax_{phase}"
    return make


for _phase in ("lift", "approach"):
    brax_envs.register_environment(f"vicjax_{_phase}", _factory(_phase))

__all__ = ["MASS_KEY", "VicjaxEnv"]
