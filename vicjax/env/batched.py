"""The batched wrapper of a single-environment core: the time limit and automatic resets.

Owns `Environment`, the base of any environment with single-environment `reset_env(key,
params)` and `step_env(state, action, params)`, a `cfg` with `num_envs`, `episode_steps`,
`act_dim` and `time_observed`, and states with the fields of `EnvState` that it reads (key, t,
obs, terminated, metrics). It acts on a batch (a leading axis of every array):

- `reset` draws num_envs environments from one key;
- `step` is `step_env` plus the time limit (a truncation, bootstrapped through, unless the
  observation carries the time, when it is the task's own end: a termination) and the reset
  of finished environments;
- `transition` is a batched `step_env` (no time limit, no reset): evaluation rollouts freeze
  finished environments themselves.

Time limits and auto-resets live here only; a library that owns them (Brax's wrappers) wraps
`step_env` instead.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


class Environment:
    """The batched wrapper of any environment with single-environment `reset_env` and
    `step_env`, a `cfg` with `num_envs` and `episode_steps`, and states with the fields of
    `EnvState` that it reads (key, t, obs, terminated, metrics). Time limit and auto-reset
    live here only."""

    def reset(self, key: jax.Array, params) -> Any:
        keys = jax.random.split(key, self.cfg.num_envs)
        return jax.vmap(self.reset_env, in_axes=(0, None))(keys, params)

    def step(self, state, action: jax.Array, params):
        """step_env, then the time limit (truncated at episode_steps unless terminated), then
        finished environments start their next episode; reward, terminated, truncated,
        final_obs and metrics still describe the step just taken."""
        self._check_action(state, action)
        return jax.vmap(self._step_and_reset, in_axes=(0, 0, None))(state, action, params)

    def transition(self, state, action: jax.Array, params):
        """Batched step_env: no time limit, no reset (evaluation rollouts freeze finished
        environments themselves)."""
        self._check_action(state, action)
        return jax.vmap(self.step_env, in_axes=(0, 0, None))(state, action, params)

    def run_on(self, params):
        """(params, ends_on_success): the params under which an evaluation rollout goes on past
        an episode's success to its time limit, and whether the episode itself ends at its
        success (then `metrics.success` must mean "reached at some step"). This base has no
        success termination to lift; an environment with one overrides it."""
        return params, False

    def _check_action(self, state, action):
        # the state's own batch: a device's share of num_envs when the batch is spread
        want = (state.t.shape[0], self.cfg.act_dim)
        if action.shape != want:
            raise ValueError(f"action must have shape {want}, got {action.shape}")

    def limited_step(self, state, action, params):
        """(state, next episode's key): step_env with the time limit applied (terminated,
        truncated and metrics.done set as `step` sets them), and the key that the next episode
        of this environment is drawn from; no reset. The one place where the time limit is
        written: `step` resets from it, and a host-side environment that resets on request
        (`vicjax.gym`) uses it as it is."""
        key, k_reset = jax.random.split(state.key)
        s = self.step_env(state._replace(key=key), action, params)
        timeout = (s.t >= self.cfg.episode_steps) & ~s.terminated
        observed = self.cfg.time_observed
        terminated = s.terminated | (timeout & observed)
        truncated = timeout & (not observed)
        done = terminated | truncated
        s = s._replace(
            terminated=terminated, truncated=truncated, metrics=s.metrics._replace(done=done)
        )
        return s, k_reset

    def _step_and_reset(self, state, action, params):
        s, k_reset = self.limited_step(state, action, params)
        fresh = self.reset_env(k_reset, params)
        nxt = jax.tree.map(lambda a, b: jnp.where(s.metrics.done, a, b), fresh, s)
        return nxt._replace(
            reward=s.reward,
            terminated=s.terminated,
            truncated=s.truncated,
            final_obs=s.obs,
            metrics=s.metrics,
        )
