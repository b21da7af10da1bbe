"""Gymnasium interface (extra `gymnasium`): vicjax's environments as `gymnasium.Env` (one
world) and a native `gymnasium.vector.VectorEnv` (N worlds in one call), NumPy in and out, so
that Stable-Baselines3, SBX, CleanRL-style scripts and anything else written for Gymnasium
run on them unchanged.

Owns the registered ids, their preset settings, and the host-side state that Gymnasium's
stateful API needs (the current `EnvState`, kept on the device between calls and replaced,
never mutated, by each call). Everything else is `UR5Env`'s: each `reset` and `step` is ONE
jitted call of `UR5Env.reset_env` / `Environment.limited_step` (one world) or of the batched
`Environment.step` (N worlds, auto-reset included), on either engine; C MuJoCo by default, as
Gymnasium users run on a CPU.

    import gymnasium, vicjax.gym
    env = gymnasium.make("vicjax/PrecisionLift-v0")                      # one world
    envs = gymnasium.make_vec("vicjax/PrecisionLift-v0", num_envs=64,
                              vectorization_mode="vector_entry_point")   # 64 in one call

Ids: `vicjax/Lift-v0` (the thesis's lift: experiments/thesis/lift_vic_1_4kg.toml),
`vicjax/PrecisionLift-v0` (the precision lift as its REPORT kept it:
experiments/precision_lift/torque_vic.toml), `vicjax/Place-v0` (the place task:
experiments/place/torque_vic.toml) and `vicjax/Approach-v0` (the thesis's approach:
experiments/thesis/approach_vic_1_4kg.toml). Every `[env]` field and the task's own `[task]`
settings are keywords (`engine="mjx"`, `mass_range=(4.0, 4.0)`, `obs="rich"`, Place-v0's
`force_limit=30.0`, ...), validated by the config's own rules: a wrong
keyword or value raises `vicjax.config.ConfigError` (a ValueError) naming the field.

Semantics:
- `reset(seed=s)` draws the episode from `jax.random.PRNGKey(s)` and repeats exactly; the
  vector env gives world i the seed s + i, as Gymnasium's own vector envs do, so it equals a
  `SyncVectorEnv` of single envs step for step.
- `terminated` and `truncated` are the trainer's (`Environment.limited_step`): success (where
  the task ends on it), a dropped cube or a diverged simulation terminate; the time limit
  truncates, unless the observation carries the time (obs "rich", "rich_error"), where it is
  the task's own end and terminates. The env owns its time limit: the ids are registered
  without Gymnasium's TimeLimit wrapper, which would call every limit a truncation.
- The vector env auto-resets in the same step (`AutoresetMode.SAME_STEP`, declared in its
  metadata): a finished world's observation is its next episode's first, and
  `info["final_obs"]`, `info["final_info"]` (with their `_` masks) hold the last one's.
- At an episode's end `info` carries the cube's mass (kg), `held` (within the goal radius for
  the last hold_steps steps), `success` (the thesis's), `dropped`, `diverged`, the episode's
  return and length. The mass is never in the observation.
- `render_mode="rgb_array"`: the project's renderer (`vicjax.render`) draws the world with
  the goal marked and the side panel (time, cube mass, stiffness per axis).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from vicjax import config as vcfg
from vicjax import env as vic_env

ENGINE = "mujoco"  # Gymnasium's users run on a CPU: C MuJoCo unless engine= says otherwise
# [env] settings of each id: the experiment files named in the docstring, less num_envs
# (Gymnasium's to choose) and engine (ENGINE); tests/test_gym.py holds them to those files.
PRESETS: dict[str, dict[str, Any]] = {
    "Lift-v0": dict(
        phase="lift", controller="vic", interface="admittance", obs="thesis", goal="thesis",
        control_dt=0.2, mass_range=(1.0, 4.0), k_range=(-1200.0, 1200.0), k_fixed=480.0,
        xi=10.0, m_d=3.0, k_ad=1.0, d_max=0.2,
    ),
    "PrecisionLift-v0": dict(
        phase="lift", task="precision", controller="vic", interface="torque", obs="rich_error",
        goal="thesis", control_dt=0.1, physics_dt=0.002, episode_steps=50,
        mass_range=(1.0, 4.0), k_range=(0.0, 8000.0), k_fixed=4000.0, k_rot=50.0, xi=0.2,
        success_dist=0.01, end_on_success=False, hold_steps=10, hold_bonus=10.0,
        stiffness_cost=1.0,
    ),
    "Place-v0": dict(
        phase="lift", task="place", controller="vic", interface="torque", obs="rich_error",
        goal="random", control_dt=0.1, physics_dt=0.002, episode_steps=50,
        mass_range=(1.0, 4.0), k_range=(0.0, 8000.0), k_fixed=4000.0, k_rot=50.0, xi=0.2,
        success_dist=0.01, end_on_success=False, hold_steps=10, hold_bonus=10.0,
        stiffness_cost=1.0,
    ),
    "Approach-v0": dict(
        phase="approach", controller="vic", interface="admittance", obs="thesis",
        goal="thesis", control_dt=0.5, success_dist=0.025, axis_tol=0.005,
        mass_range=(1.0, 4.0), k_range=(-600.0, 600.0), k_fixed=480.0, xi=10.0, m_d=3.0,
        k_ad=1.0, d_max=0.2,
    ),
}  # fmt: skip
NAMESPACE = "vicjax"
INFO_KEYS = (
    "mass", "held", "success", "dropped", "diverged", "episode_return", "episode_length",
    "peak_force",  # N, the task's contact force at its largest (the place task's push; else 0)
)  # fmt: skip


def settings(preset: str, num_envs: int, kwargs: dict[str, Any]) -> vcfg.Config:
    """The validated config of `preset` with the keywords on top (ConfigError naming the
    field for a wrong one)."""
    if preset not in PRESETS:
        raise vcfg.ConfigError(f"preset must be one of {list(PRESETS)}, got {preset!r}")
    if "num_envs" in kwargs:
        raise vcfg.ConfigError(
            "env.num_envs is not a keyword here: one world is gymnasium.make's, N worlds "
            "gymnasium.make_vec(..., num_envs=N, vectorization_mode='vector_entry_point')"
        )
    fields = {"engine": ENGINE, **PRESETS[preset], **kwargs, "num_envs": num_envs}
    fields = {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}
    # a keyword that is a task's own setting (the place task's force_limit, ...) is its [task]
    task = {k: fields.pop(k) for k in list(fields) if k in vcfg.TASK_KEYS}
    return vcfg.from_dict({"env": fields, "task": task})


@dataclasses.dataclass(frozen=True, eq=False)
class _Programs:
    """One configuration's environment and its jitted calls, made once per process and
    shared by every env of that configuration (a DummyVecEnv of single envs compiles once)."""

    env: vic_env.UR5Env
    reset: Any
    step: Any


def _outputs(env: vic_env.UR5Env, s, action, params):
    """What crosses to the host after a step: the observation, the reward, the flags, the
    final observation, the per-episode info and the stiffness the action chose."""
    m = s.metrics
    k = env.interface.stiffness(params.controller, jnp.clip(action, -1.0, 1.0), params)
    info = {key: getattr(m, key) for key in INFO_KEYS}
    return dict(
        obs=s.obs, reward=s.reward, terminated=s.terminated, truncated=s.truncated,
        final_obs=s.final_obs, info=info, stiffness=k,
    )  # fmt: skip


@functools.cache
def _single(cfg: vic_env.EnvConfig) -> _Programs:
    env = vic_env.UR5Env.create(cfg)

    def reset(key, params):
        s = env.reset_env(key, params)
        return s, jax.random.split(s.key)[1]

    def step(s, action, params):
        s, k_next = env.limited_step(s, action, params)
        return s, k_next, _outputs(env, s, action, params)

    return _Programs(env, jax.jit(reset), jax.jit(step))


@functools.cache
def _vector(cfg: vic_env.EnvConfig) -> _Programs:
    env = vic_env.UR5Env.create(cfg)

    def reset(keys, params):
        s = jax.vmap(env.reset_env, in_axes=(0, None))(keys, params)
        return s, jax.vmap(lambda k: jax.random.split(k)[1])(s.key)

    def step(s, action, params):
        s = env.step(s, action, params)  # SAME_STEP auto-reset: Environment.step's own
        k_next = jax.vmap(lambda k: jax.random.split(k)[1])(s.key)
        return s, k_next, jax.vmap(_outputs, in_axes=(None, 0, 0, None))(env, s, action, params)

    return _Programs(env, jax.jit(reset), jax.jit(step))


def _spaces(cfg: vic_env.EnvConfig, dtype):
    obs = spaces.Box(-np.inf, np.inf, (cfg.obs_dim,), dtype)
    act = spaces.Box(-1.0, 1.0, (cfg.act_dim,), np.float32)
    return obs, act


def _render_lines(cfg: vic_env.EnvConfig, t: int, mass: float) -> list[str]:
    return [f"t = {t * cfg.period:.1f} s", f"cube {mass:.2f} kg"]


class SingleEnv(gymnasium.Env):
    """One world of a vicjax environment (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, preset: str = "PrecisionLift-v0", render_mode: str | None = None, **kw):
        self.config = settings(preset, 1, kw)
        self.params = self.config.hyper().env
        self._p = _single(self.config.spec().env)
        cfg = self._p.env.cfg
        dtype = vic_env.float_dtype()
        self.observation_space, self.action_space = _spaces(cfg, np.dtype(dtype))
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / cfg.period, 6)}
        self._state = None
        self._next_key = None
        self._k = np.zeros(3)
        self._renderer = None

    @property
    def env_config(self) -> vic_env.EnvConfig:
        return self._p.env.cfg

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            key = jax.random.PRNGKey(seed)
        elif self._next_key is None:
            key = jax.random.PRNGKey(int(self.np_random.integers(2**31 - 1)))
        else:
            key = self._next_key
        self._state, self._next_key = self._p.reset(key, self.params)
        self._k = np.zeros(3)
        return np.asarray(self._state.obs), {}

    def step(self, action):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = jnp.asarray(np.asarray(action, np.float32).reshape(self.action_space.shape))
        self._state, self._next_key, out = self._p.step(self._state, a, self.params)
        out = jax.device_get(out)
        self._k = np.asarray(out["stiffness"])
        terminated, truncated = bool(out["terminated"]), bool(out["truncated"])
        info = {}
        if terminated or truncated:
            info = {k: _scalar(out["info"][k]) for k in INFO_KEYS}
        return np.asarray(out["obs"]), float(out["reward"]), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        s = jax.device_get(self._state)
        if self._renderer is None:
            from vicjax.render import SceneRenderer

            self._renderer = SceneRenderer(self._p.env.robot.mj_model)
        lines = _render_lines(self.env_config, int(s.t), float(s.mass))
        return self._renderer.frame(s.data.qpos, s.goal, lines, self._k)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class VectorEnv(gymnasium.vector.VectorEnv):
    """N worlds of a vicjax environment stepped in one jitted call (see the module
    docstring); auto-reset in the same step."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int,
        preset: str = "PrecisionLift-v0",
        render_mode: str | None = None,
        **kw,
    ):
        self.config = settings(preset, num_envs, kw)
        self.params = self.config.hyper().env
        self._p = _vector(self.config.spec().env)
        cfg = self._p.env.cfg
        self.num_envs = num_envs
        dtype = np.dtype(vic_env.float_dtype())
        self.single_observation_space, self.single_action_space = _spaces(cfg, dtype)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / cfg.period, 6)}
        self._state = None
        self._next_keys = None
        self._k = np.zeros((num_envs, 3))
        self._renderer = None

    @property
    def env_config(self) -> vic_env.EnvConfig:
        return self._p.env.cfg

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed if seed is None or isinstance(seed, int) else int(seed[0]))
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else seed
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} ints, got {seed!r}")
            keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        elif self._next_keys is None:
            first = int(self.np_random.integers(2**31 - 1 - self.num_envs))
            keys = jnp.stack([jax.random.PRNGKey(first + i) for i in range(self.num_envs)])
        else:
            keys = self._next_keys
        self._state, self._next_keys = self._p.reset(keys, self.params)
        self._k = np.zeros((self.num_envs, 3))
        return np.asarray(self._state.obs), {}

    def step(self, actions):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = np.asarray(actions, np.float32).reshape(self.action_space.shape)
        self._state, self._next_keys, out = self._p.step(self._state, jnp.asarray(a), self.params)
        out = jax.device_get(out)
        self._k = np.asarray(out["stiffness"])
        terminated = np.asarray(out["terminated"], bool)
        truncated = np.asarray(out["truncated"], bool)
        done = terminated | truncated
        infos: dict[str, Any] = {}
        if done.any():
            # the layout Gymnasium's own vector envs give (each entry with its `_` mask)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = np.asarray(out["final_obs"][i])
            final_info: dict[str, Any] = {}
            for k in INFO_KEYS:
                kind = type(_scalar(out["info"][k][0]))
                final_info[k] = np.where(done, out["info"][k], 0).astype(kind)
                final_info[f"_{k}"] = done.copy()
            infos = {"final_obs": final_obs, "_final_obs": done.copy(),
                     "final_info": final_info, "_final_info": done.copy()}  # fmt: skip
        obs = np.asarray(out["obs"])
        return obs, np.asarray(out["reward"], np.float64), terminated, truncated, infos

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        s = jax.device_get(self._state)
        if self._renderer is None:
            from vicjax.render import SceneRenderer

            self._renderer = SceneRenderer(self._p.env.robot.mj_model)
        return tuple(
            self._renderer.frame(
                s.data.qpos[i], s.goal[i],
                _render_lines(self.env_config, int(s.t[i]), float(s.mass[i])), self._k[i],
            )
            for i in range(self.num_envs)
        )  # fmt: skip

    def close_extras(self, **kwargs):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _scalar(x):
    """A NumPy scalar as the Python value a Gymnasium info holds (bool, int or float)."""
    x = np.asarray(x)
    if x.dtype == bool:
        return bool(x)
    if np.issubdtype(x.dtype, np.integer):
        return int(x)
    return float(x)


def register() -> None:
    """Registers the ids (importing this module does; repeated calls are harmless)."""
    for name in PRESETS:
        env_id = f"{NAMESPACE}/{name}"
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="vicjax.gym:SingleEnv",
            vector_entry_point="vicjax.gym:VectorEnv",
            kwargs={"preset": name},
            max_episode_steps=None,  # the env owns its time limit (see the module docstring)
            disable_env_checker=False,
        )


register()

__all__ = ["ENGINE", "PRESETS", "SingleEnv", "VectorEnv", "register", "settings"]
