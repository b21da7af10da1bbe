"""Typed run configuration: TOML sections [env], [td3], [train] (and [sweep] for sweeps).

Owns loading (`tomllib`), `--set section.key=value` overrides written in TOML syntax, type and
range validation before anything compiles (errors name the field and what is allowed), the
split into static settings (shapes, counts, names: changing one recompiles) and traced
hyperparameters (floats a sweep may vmap over), and writing the resolved config back as TOML.
Derived values (substeps, thesis defaults filled in) are computed, never written back into the
user's sections.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

from vicjax import dynamics as dyn
from vicjax import env as vic_env
from vicjax import robot
from vicjax.td3 import TD3Config, TD3Hparams


class ConfigError(ValueError):
    """A config that cannot run; the message names the field or file and what is allowed."""


def _range(lo=None, hi=None, lo_open=False, hi_open=False):
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}


@dataclasses.dataclass(frozen=True)
class EnvSection:
    phase: str = "lift"
    controller: str = "vic"
    interface: str = "admittance"
    obs: str = "thesis"
    goal: str = "thesis"
    num_envs: int = 16
    control_dt: float = 0.0  # s; 0 means the thesis's period for the phase
    physics_dt: float = 0.002
    episode_steps: int = 50
    ik_iters: int = 8
    mass_range: tuple[float, float] = (1.0, 4.0)  # kg
    k_range: tuple[float, float] = (-1200.0, 1200.0)  # N/m at actions -1 and +1
    k_fixed: float = 480.0
    k_rot: float = 50.0
    xi: float = 10.0
    m_d: float = 3.0
    k_ad: float = 1.0
    d_max: float = 0.2
    success_dist: float = 0.0  # m; 0 means the thesis's radius for the phase
    axis_tol: float = 0.0  # m; 0 means the thesis's tolerance for the phase
    drop_dist: float = 0.03


@dataclasses.dataclass(frozen=True)
class TD3Section:
    lr: float = 3e-5  # actor and critic, unless actor_lr / critic_lr are set (> 0)
    actor_lr: float = 0.0
    critic_lr: float = 0.0
    gamma: float = 0.9
    tau: float = 0.01
    policy_delay: int = 3
    batch_size: int = 300
    buffer_size: int = 500_000
    warmup_steps: int = 300  # env steps of uniformly random actions before the policy acts
    explore_noise: float = 0.1
    target_noise: float = 0.1
    target_noise_clip: float = 0.2
    updates_per_iteration: int = 1  # gradient updates after each step of all environments
    reward_norm: bool = True
    actor_hidden: tuple[int, ...] = (256, 256, 256, 256)
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    max_grad_norm: float = 0.0  # 0: no clipping


@dataclasses.dataclass(frozen=True)
class TrainSection:
    seed: int = 0
    iterations: int = 450 * 50  # steps of all environments (thesis: 450 episodes x 50 steps)
    chunk: int = 50  # iterations per jitted chunk between host-side logging
    checkpoint_every: int = 10  # chunks
    eval_episodes: int = 256
    # devices a run spreads over (0: every visible one): a single run shards its environment
    # batch (learner replicated, gradients averaged); a sweep shards its members
    devices: int = 1


@dataclasses.dataclass(frozen=True)
class Config:
    env: EnvSection = EnvSection()
    td3: TD3Section = TD3Section()
    train: TrainSection = TrainSection()
    sweep: dict = dataclasses.field(default_factory=dict)  # parsed by vicjax.sweep

    # ---- derived views ------------------------------------------------------------------
    def env_config(self, num_envs: int | None = None) -> vic_env.EnvConfig:
        e = self.env
        return vic_env.EnvConfig(
            phase=e.phase,
            controller=e.controller,
            interface=e.interface,
            obs=e.obs,
            goal=e.goal,
            num_envs=num_envs or e.num_envs,
            control_dt=e.control_dt or None,
            physics_dt=e.physics_dt,
            episode_steps=e.episode_steps,
            ik_iters=e.ik_iters,
        )

    def env_params(self) -> vic_env.EnvParams:
        e = self.env
        law = dyn.LawParams(
            k_low=e.k_range[0],
            k_high=e.k_range[1],
            k_fixed=e.k_fixed,
            k_rot=e.k_rot,
            xi=e.xi,
            m_d=e.m_d,
            k_ad=e.k_ad,
            d_max=e.d_max,
        )
        p = vic_env.default_params(self.env_config(), law=law)
        return p._replace(
            mass_low=e.mass_range[0],
            mass_high=e.mass_range[1],
            success_dist=e.success_dist or p.success_dist,
            axis_tol=e.axis_tol or p.axis_tol,
            drop_dist=e.drop_dist,
        )

    def td3_config(self) -> TD3Config:
        cfg = self.env_config()
        t = self.td3
        return TD3Config(
            obs_dim=cfg.obs_dim,
            act_dim=cfg.act_dim,
            actor_hidden=tuple(t.actor_hidden),
            critic_hidden=tuple(t.critic_hidden),
            policy_delay=t.policy_delay,
            reward_norm=t.reward_norm,
            max_grad_norm=t.max_grad_norm or None,
        )

    def td3_hparams(self) -> TD3Hparams:
        t = self.td3
        return TD3Hparams(
            actor_lr=t.actor_lr or t.lr,
            critic_lr=t.critic_lr or t.lr,
            gamma=t.gamma,
            tau=t.tau,
            target_noise=t.target_noise,
            target_noise_clip=t.target_noise_clip,
            explore_noise=t.explore_noise,
        )


SECTIONS = {"env": EnvSection, "td3": TD3Section, "train": TrainSection}

# Allowed values and ranges, checked before anything compiles.
CHOICES = {
    "env.phase": dyn.PHASES,
    "env.controller": dyn.CONTROLLERS,
    "env.interface": robot.INTERFACES,
    "env.obs": vic_env.OBS_MODES,
    "env.goal": vic_env.GOAL_MODES,
}
RANGES = {
    "env.num_envs": _range(1, 1 << 20),
    "env.control_dt": _range(0.0, 2.0),
    "env.physics_dt": _range(1e-4, 0.02),
    "env.episode_steps": _range(1, 10_000),
    "env.ik_iters": _range(1, 100),
    "env.k_fixed": _range(-1e5, 1e5),
    "env.k_rot": _range(0.0, 1e4),
    "env.xi": _range(0.0, 100.0),
    "env.m_d": _range(0.0, 1e3, lo_open=True),
    "env.k_ad": _range(0.0, 1e5),
    "env.d_max": _range(0.0, 1.0, lo_open=True),
    "env.success_dist": _range(0.0, 0.5),
    "env.axis_tol": _range(0.0, 0.5),
    "env.drop_dist": _range(0.0, 0.5, lo_open=True),
    "td3.lr": _range(0.0, 1.0, lo_open=True),
    "td3.actor_lr": _range(0.0, 1.0),
    "td3.critic_lr": _range(0.0, 1.0),
    "td3.gamma": _range(0.0, 1.0, hi_open=True),
    "td3.tau": _range(0.0, 1.0, lo_open=True),
    "td3.policy_delay": _range(1, 1000),
    "td3.batch_size": _range(1, 1 << 20),
    "td3.buffer_size": _range(1, 1 << 28),
    "td3.warmup_steps": _range(0, 1 << 40),
    "td3.explore_noise": _range(0.0, 10.0),
    "td3.target_noise": _range(0.0, 10.0),
    "td3.target_noise_clip": _range(0.0, 10.0),
    "td3.updates_per_iteration": _range(0, 100_000),
    "td3.max_grad_norm": _range(0.0, 1e6),
    "train.seed": _range(0, 2**31 - 1),
    "train.iterations": _range(1, 1 << 40),
    "train.chunk": _range(1, 1 << 20),
    "train.checkpoint_every": _range(1, 1 << 20),
    "train.eval_episodes": _range(1, 1 << 24),
    "train.devices": _range(0, 4096),
}


def _fmt_range(r) -> str:
    lo = "(" if r["lo_open"] else "["
    hi = ")" if r["hi_open"] else "]"
    return f"{lo}{r['lo']:g}, {r['hi']:g}{hi}"


def _in_range(v, r) -> bool:
    if r["lo"] is not None and (v < r["lo"] or (r["lo_open"] and v == r["lo"])):
        return False
    return not (r["hi"] is not None and (v > r["hi"] or (r["hi_open"] and v == r["hi"])))


def _coerce(field: str, value: Any, typ: Any) -> Any:
    """Checks a TOML value against a dataclass field's type; ints are accepted for floats."""
    origin = typing.get_origin(typ)
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{field} must be true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{field} must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{field} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{field} must be finite, got {value!r}")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{field} must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(typ)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{field} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            if not value:
                raise ConfigError(f"{field} must not be empty")
            return tuple(_coerce(f"{field}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{field} must have {len(args)} entries, got {len(value)}")
        return tuple(
            _coerce(f"{field}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    raise ConfigError(f"{field}: unsupported type {typ}")  # pragma: no cover


def _section(name: str, cls, raw: dict) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"[{name}] must be a table, got {raw!r}")
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in raw.items():
        if key not in hints:
            raise ConfigError(f"unknown key {name}.{key} (allowed: {', '.join(known)})")
        values[key] = _coerce(f"{name}.{key}", value, hints[key])
    return cls(**values)


def _validate(cfg: Config) -> None:
    for section in SECTIONS:
        obj = getattr(cfg, section)
        for f in dataclasses.fields(obj):
            key = f"{section}.{f.name}"
            v = getattr(obj, f.name)
            if key in CHOICES and v not in CHOICES[key]:
                raise ConfigError(f"{key} must be one of {list(CHOICES[key])}, got {v!r}")
            if key in RANGES and not _in_range(v, RANGES[key]):
                raise ConfigError(f"{key} must lie in {_fmt_range(RANGES[key])}, got {v!r}")
    e, t = cfg.env, cfg.td3
    lo, hi = e.mass_range
    if not (0.0 < lo <= hi <= robot.MAX_CUBE_MASS):
        raise ConfigError(
            f"env.mass_range must satisfy 0 < low <= high <= {robot.MAX_CUBE_MASS:g} kg, "
            f"got [{lo:g}, {hi:g}]"
        )
    if not e.k_range[0] <= e.k_range[1]:
        raise ConfigError(
            f"env.k_range must be [low, high] with low <= high, got {list(e.k_range)}"
        )
    for i, h in enumerate(t.actor_hidden + t.critic_hidden):
        if not 1 <= h <= 65536:
            raise ConfigError(f"td3 hidden layer sizes must lie in [1, 65536], got {h} (entry {i})")
    if t.batch_size > t.buffer_size:
        raise ConfigError(
            f"td3.batch_size ({t.batch_size}) must not exceed td3.buffer_size ({t.buffer_size})"
        )
    if e.num_envs > t.buffer_size:
        raise ConfigError(
            f"env.num_envs ({e.num_envs}) must not exceed td3.buffer_size ({t.buffer_size})"
        )
    try:
        cfg.env_config()
    except ValueError as err:
        raise ConfigError(str(err)) from None


def parse_override(text: str) -> tuple[str, str, Any]:
    """'section.key=value' with value in TOML syntax -> (section, key, value)."""
    if "=" not in text:
        raise ConfigError(f"--set needs section.key=value, got {text!r}")
    path, raw = text.split("=", 1)
    parts = path.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"--set key must be section.key, got {path.strip()!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise ConfigError(
            f"--set {path.strip()}: {raw.strip()!r} is not a TOML value (quote strings: "
            f"'{path.strip()}=\"text\"')"
        ) from None
    return parts[0], parts[1], value


def from_dict(raw: dict, overrides: typing.Sequence[str] = ()) -> Config:
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    for text in overrides:
        section, key, value = parse_override(text)
        raw.setdefault(section, {})
        if not isinstance(raw[section], dict):
            raise ConfigError(f"[{section}] must be a table")
        raw[section][key] = value
    for name in raw:
        if name not in SECTIONS and name != "sweep":
            raise ConfigError(f"unknown section [{name}] (allowed: env, td3, train, sweep)")
    sections = {n: _section(n, cls, raw.get(n, {})) for n, cls in SECTIONS.items()}
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ConfigError("[sweep] must be a table")
    cfg = Config(**sections, sweep=sweep)
    _validate(cfg)
    return cfg


def as_raw(cfg: Config) -> dict:
    """The [env], [td3], [train] sections as plain TOML-like tables (for from_dict)."""
    raw = {n: dataclasses.asdict(getattr(cfg, n)) for n in SECTIONS}
    return {
        n: {k: list(v) if isinstance(v, tuple) else v for k, v in s.items()} for n, s in raw.items()
    }


def load(path: str | Path, overrides: typing.Sequence[str] = ()) -> Config:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from None
    return from_dict(raw, overrides)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml_key(k: str) -> str:
    """A bare key where TOML allows one; quoted otherwise ("td3.lr" must not become a table)."""
    bare = k and all(c.isalnum() or c in "_-" for c in k)
    return k if bare else _toml_value(k)


def to_toml(cfg: Config) -> str:
    """The resolved config (every field, defaults included) as TOML that `load` reads back."""
    out = []
    for name in SECTIONS:
        out.append(f"[{name}]")
        obj = getattr(cfg, name)
        for f in dataclasses.fields(obj):
            out.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}")
        out.append("")
    if cfg.sweep:
        out.append("[sweep]")
        for k, v in cfg.sweep.items():
            out.append(f"{_toml_key(k)} = {_toml_value(v)}")
        out.append("")
    return "\n".join(out)
