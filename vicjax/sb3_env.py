"""Stable-Baselines3 adapter (extra `peers`): vicjax's native Gymnasium vector env
(`vicjax.gym.VectorEnv`, N worlds in one jitted call) as an SB3 `VecEnv`, so SB3 and SBX train
on N worlds without a `DummyVecEnv` calling N single envs one after another.

Owns the translation to SB3's vector conventions and nothing else; it behaves as SB3's own
`DummyVecEnv` over N `vicjax.gym.SingleEnv`s does (tests/test_peers_adapters.py holds them
equal step for step):
- `dones` is terminated or truncated; `infos[i]["TimeLimit.truncated"]` says which (SB3's
  off-policy algorithms bootstrap through a truncation from `infos[i]["terminal_observation"]`);
- a finished world is reset in the same step (the vector env's own auto-reset) and its last
  observation is `infos[i]["terminal_observation"]`, with the episode's mass, held flag and
  return beside it;
- `seed(s)` seeds world i with s + i at the next `reset()`, as SB3's VecEnvs do.

    venv = vicjax.sb3_env.VecEnv(vicjax.gym.VectorEnv(16, "PrecisionLift-v0"))
    model = stable_baselines3.TD3("MlpPolicy", venv)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as SB3VecEnv

from vicjax.gym import INFO_KEYS
from vicjax.gym import VectorEnv as GymVectorEnv


class VecEnv(SB3VecEnv):
    """A `vicjax.gym.VectorEnv` behind SB3's `VecEnv` interface."""

    def __init__(self, venv: GymVectorEnv):
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.render_mode = venv.render_mode
        self._actions = None

    def reset(self):
        seeds = None if any(s is None for s in self._seeds) else [int(s) for s in self._seeds]
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in range(self.num_envs):
            if dones[i]:
                final = info["final_info"]
                infos[i] = {k: final[k][i].item() for k in INFO_KEYS}
                infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self):
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError("the worlds share one vector env: set attributes on it directly")

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        raise AttributeError("the worlds share one vector env: call its methods directly")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


__all__ = ["VecEnv"]
