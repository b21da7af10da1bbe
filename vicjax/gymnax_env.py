"""gymnax adapter (extra `peers`; gymnax 0.0.9, the API rejax steps): a vicjax environment as
`gymnax.environments.environment.Environment`, so rejax's vmapped trainers (TD3, SAC, PPO)
and other gymnax code run on it unchanged, in one jitted program with everything else.

Owns the translation of names and nothing else: gymnax's `step_env(key, state, action,
params)` is `Environment.limited_step` (the trainer's own time limit, so both agree on where
an episode ends), its `reset_env(key, params)` is `UR5Env.reset_env`, and gymnax's own
`step` adds the auto-reset from its key. Its params are `GymnaxParams`: vicjax's traced
`EnvParams` and the episode length (gymnax's `max_steps_in_episode`).

gymnax 0.0.9 returns one `done` for both ends of an episode, and rejax does not bootstrap
through it; a time limit that truncates (the thesis's observation, without the time) is
therefore learned as a termination there. Where the time is observed (the precision lift's
rich_error) the limit is a termination anyway, and nothing is lost. `info` carries
`terminated` and `truncated` apart for code that reads them, and the mass and held flag
(never observed).

    env = GymnaxEnv.create(vicjax.gym.settings("PrecisionLift-v0", 1, {}).spec().env)
    params = env.default_params
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

from vicjax import env as vic_env


@struct.dataclass
class GymnaxParams:
    """gymnax's params: vicjax's traced environment parameters and the episode length."""

    env: vic_env.EnvParams
    max_steps_in_episode: int = struct.field(pytree_node=False, default=50)


class GymnaxEnv(environment.Environment):
    """One vicjax environment behind gymnax's `reset(key, params)` / `step(key, state, action,
    params)`."""

    def __init__(self, ur5: vic_env.UR5Env, params: vic_env.EnvParams | None = None):
        super().__init__()
        self.ur5 = ur5
        self._params = ur5.default_params() if params is None else params

    def __deepcopy__(self, memo):
        # gymnax's contract: an environment is pure functions, its state and params explicit.
        # The C engine's host worlds behind it cannot be copied and need not be (rejax deep-
        # copies its config, this env included): copies share them.
        return self

    @classmethod
    def create(cls, cfg: vic_env.EnvConfig, params: vic_env.EnvParams | None = None):
        return cls(vic_env.UR5Env.create(cfg), params)

    @property
    def default_params(self) -> GymnaxParams:
        return GymnaxParams(env=self._params, max_steps_in_episode=self.ur5.cfg.episode_steps)

    def step_env(self, key, state: vic_env.EnvState, action, params: GymnaxParams):
        del key  # the state carries its own; gymnax's key draws the next episode (its reset)
        s, _ = self.ur5.limited_step(state, action, params.env)
        done = s.terminated | s.truncated
        m = s.metrics
        info: dict[str, Any] = {
            "terminated": s.terminated,
            "truncated": s.truncated,
            "discount": 1.0 - s.terminated.astype(jnp.float32),
            "mass": m.mass,
            "held": m.held,
            "episode_return": m.episode_return,
        }
        return jax.lax.stop_gradient(s.obs), jax.lax.stop_gradient(s), s.reward, done, info

    def reset_env(self, key, params: GymnaxParams):
        s = self.ur5.reset_env(key, params.env)
        return s.obs, s

    def get_obs(self, state: vic_env.EnvState, params=None, key=None):
        return state.obs

    def is_terminal(self, state: vic_env.EnvState, params: GymnaxParams):
        return state.terminated | state.truncated

    @property
    def name(self) -> str:
        c = self.ur5.cfg
        return f"vicjax-{c.phase}-{c.task}-{c.interface}"

    @property
    def num_actions(self) -> int:
        return self.ur5.cfg.act_dim

    def action_space(self, params: GymnaxParams | None = None):
        return spaces.Box(-1.0, 1.0, (self.ur5.cfg.act_dim,), jnp.float32)

    def observation_space(self, params: GymnaxParams | None = None):
        return spaces.Box(-jnp.inf, jnp.inf, (self.ur5.cfg.obs_dim,), jnp.float32)


__all__ = ["GymnaxEnv", "GymnaxParams"]
