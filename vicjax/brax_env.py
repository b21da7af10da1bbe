"""Brax adapter (extra `brax`): vicjax's environments as `brax.envs.Env`, so Brax's own
trainers (PPO, SAC, ...) run on them unchanged.

Registered names: `vicjax_lift` and `vicjax_approach`. Keyword arguments are EnvConfig fields
(phase excepted) plus `params=EnvParams(...)`. Brax batches and resets with its own wrappers,
so each Brax env is one vicjax environment; vicjax's own time limit and failure terminations
still apply, and `info["truncation"]` tells Brax's trainers which episode ends to bootstrap
through. Only this module imports brax: the core of vicjax never does. Importing it restores
`jax.device_put_replicated`, which Brax 0.14's trainers call and current jax has removed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import envs as brax_envs
from brax.envs.base import State

from vicjax import env as vic_env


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
    """One vicjax environment behind Brax's `reset(rng)` / `step(state, action)` interface."""

    def __init__(self, phase: str = "lift", params: vic_env.EnvParams | None = None, **config):
        cfg = vic_env.EnvConfig(phase=phase, num_envs=1, **config)
        self._env = vic_env.LiftEnv.create(cfg)
        self._params = params if params is not None else vic_env.default_params(cfg)
        vic_env.check_params(self._params)

    @property
    def config(self) -> vic_env.EnvConfig:
        return self._env.cfg

    def reset(self, rng: jax.Array) -> State:
        s = self._env._reset_one(rng, self._params)
        return self._wrap(s)

    def step(self, state: State, action: jax.Array) -> State:
        s = self._env._step_one(state.pipeline_state, action, self._params)
        return self._wrap(s, state.info)

    def _wrap(self, s: vic_env.EnvState, info: dict | None = None) -> State:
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
        info = dict(info or {})
        info["truncation"] = s.truncated.astype(jnp.float32)
        return State(
            pipeline_state=s,
            obs=s.obs,
            reward=s.reward,
            done=(s.terminated | s.truncated).astype(jnp.float32),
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
        return "mjx"


def _factory(phase: str):
    def make(**kwargs) -> VicjaxEnv:
        return VicjaxEnv(phase=phase, **kwargs)

    make.__name__ = f"vicjax_{phase}"
    return make


for _phase in ("lift", "approach"):
    brax_envs.register_environment(f"vicjax_{_phase}", _factory(_phase))

__all__ = ["VicjaxEnv"]
