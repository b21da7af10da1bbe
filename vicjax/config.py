"""Typed run configuration: TOML sections [env], [td3], [train], [task] (the chosen task's own
settings, declared by the task) and [sweep] for sweeps.

Owns loading (`tomllib`), `--set section.key=value` overrides written in TOML syntax, and the
one contract between a config and the jitted core. Every field is declared once, with its
role, its range or choices, where its section declares it:

- `static`: shapes, counts, names and flags that the program is built from; they go into the
  hashable `TrainSpec` (`Config.spec()`), and two values are two programs;
- `traced`: floats (and the controller's index) that go into `Hyper` (`Config.hyper()`), so a
  sweep may vmap over them inside one program;
- `host`: settings of the host loop (seed, iterations, evaluation size, checkpoints, devices)
  that no program reads.

One validator per rule, before anything compiles; errors name the field and what is allowed.
Derived values are computed (`spec()`, `hyper()`), never written back into the sections; the
resolved config is written as TOML next to a run's outputs.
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
from vicjax.trainer import Hyper, TrainSpec

ROLES = ("static", "traced", "host")


class ConfigError(ValueError):
    """A config that cannot run; the message names the field or file and what is allowed."""


def _f(
    default, role, lo=None, hi=None, *, lo_open=False, hi_open=False, choices=None, doc="",
    contract=False,
):  # fmt: skip
    """A config field: its default, role and allowed values, declared once. `contract`: the
    field is part of a trained policy's contract (what its observation holds, what its action
    means), so a policy is judged only with the value it was trained with (`for_judging`)."""
    meta = {"role": role, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}
    meta.update(choices=choices, doc=doc, contract=contract)
    return dataclasses.field(default=default, metadata=meta)


INF = math.inf
# The K_a term of the thesis code's admittance (env.law = "thesis_code", SPEC 2b): "as_written"
# takes each phase's sign from its listing (the lift subtracts K_a (x_d - x_m), the approach adds
# it); "restoring" adds it in both (Eq. 3.2's sign: the spring pulls toward the goal).
K_AD_SIGNS = ("as_written", "restoring")
# thesis_code's learned K range: the code's K = k a on [-k, k], or any [low, high] within it
CODE_K_RANGES = ("symmetric", "free")
# |K| per cm beyond which a thesis_code stiffness is taken for N/m written in the wrong law:
# the code used +-12 (lift), +-6 (approach), +-60 (pd lift), 4.8 (fixed); at the lift's
# t = 0.2 s its settled error map e <- e - (t^2 / M_d) (K - 1) e already diverges at K ~ 151.
CODE_K_LIMIT = 150.0


# The environment's defaults are the environment's own (EnvConfig, EnvParams, LawParams): each
# written once, there; a section field adds its role, range and documentation.
_ENV, _PAR, _LAW = vic_env.EnvConfig(), vic_env.EnvParams(), dyn.LawParams()


@dataclasses.dataclass(frozen=True)
class EnvSection:
    phase: str = _f(_ENV.phase, "static", choices=vic_env.PHASES, contract=True)
    controller: str = _f(
        dyn.CONTROLLERS[_PAR.controller], "traced", choices=dyn.CONTROLLERS, contract=True
    )
    interface: str = _f(_ENV.interface, "static", choices=robot.INTERFACES, contract=True)
    obs: str = _f(_ENV.obs, "static", choices=vic_env.OBS_MODES, contract=True)
    goal: str = _f(_ENV.goal, "static", choices=vic_env.GOAL_MODES)
    num_envs: int = _f(_ENV.num_envs, "static", 1, 1 << 20)
    control_dt: float = _f(
        _ENV.control_dt, "static", 0.0, 2.0, lo_open=True,
        doc="s, the move time: the law's dt (the code's t) and the servo ramp's duration; the "
        "period is control_dt + settle_dt; thesis 0.2 lift, 0.5 approach",
    )  # fmt: skip
    physics_dt: float = _f(_ENV.physics_dt, "static", 1e-4, 0.02)
    episode_steps: int = _f(_ENV.episode_steps, "static", 1, 10_000)
    ik_iters: int = _f(_ENV.ik_iters, "static", 1, 100)
    law: str = _f(
        _ENV.law, "static", choices=dyn.LAWS, contract=True,
        doc="the admittance law: the thesis's equations in SI (SPEC 2) or its code (SPEC 2b)",
    )  # fmt: skip
    servo: str = _f(
        _ENV.servo, "static", choices=robot.SERVOS,
        doc="arm joint servos: plain (sag under the arm's weight) or gravcomp (g(q) added)",
    )  # fmt: skip
    settle_dt: float = _f(
        _ENV.settle_dt, "static", 0.0, 2.0,
        doc="s the joint target is held after the move, before the next observation; the "
        "period is control_dt + settle_dt (thesis code: 0.5 s - t)",
    )  # fmt: skip
    mass_range: tuple[float, float] = _f((_PAR.mass_low, _PAR.mass_high), "traced", doc="kg")
    # The law's constants. thesis_code reads them in the code's units: positions in cm, so K
    # and K_a are per cm (x 100 for N/m) while D = xi K and D_a = xi K_a act on m/s.
    k_range: tuple[float, float] = _f(
        (_LAW.k_low, _LAW.k_high), "traced", -1e5, 1e5, contract=True,
        doc="K at action -1, +1 of vic and pd: N/m; thesis_code: per cm and symmetric, K = k a "
        "(code: +-12 lift, +-6 approach, +-60 pd lift), unless env.code_k_range = free",
    )  # fmt: skip
    code_k_range: str = _f(
        "symmetric", "host", choices=CODE_K_RANGES,
        doc="thesis_code's k_range: symmetric, the code's K = k a; free, any [low, high] with "
        "-high <= low < high (not the code's: e.g. [0, 60] puts a = 0 at 30 per cm)",
    )  # fmt: skip
    k_fixed: float = _f(
        _LAW.k_fixed,
        "traced",
        -1e5,
        1e5,
        contract=True,
        doc="fixed's K: N/m; thesis_code per cm (4.8)",
    )
    k_rot: float = _f(
        _LAW.k_rot, "traced", 0.0, 1e4, doc="rotational K (never reaches thesis_code's p_c)"
    )
    xi: float = _f(_LAW.xi, "traced", 0.0, 100.0, doc="D = xi K, D_ad = xi K_ad (the code's eps)")
    m_d: float = _f(_LAW.m_d, "traced", 0.0, 1e3, lo_open=True, doc="admittance inertia M_d")
    k_ad: float = _f(
        _LAW.k_ad, "traced", 0.0, 1e5, doc="admittance K_ad: N/m; thesis_code per cm (K_a)"
    )
    k_ad_sign: str = _f(
        "as_written", "traced", choices=K_AD_SIGNS,
        doc="thesis_code's K_a term: the listings' per-phase sign, or restoring in both",
    )  # fmt: skip
    d_max: float = _f(_LAW.d_max, "traced", 0.0, 1.0, lo_open=True, doc="m, per-axis step clip")
    payload_comp: float = _f(
        _PAR.payload_comp, "traced", 0.0, 2.0,
        doc="fraction of the held cube's weight the servos feed forward (1: the true mass)",
    )  # fmt: skip
    measure_offset: tuple[float, float, float] = _f(
        _PAR.measure_offset, "traced", -0.2, 0.2, contract=True,
        doc="m, world: the point observed, rewarded and judged, from the TCP the law drives "
        "(the thesis lift code's finger link: [0, 0, 0.056])",
    )  # fmt: skip
    success_dist: float = _f(
        _PAR.success_dist, "traced", 0.0, 0.5, doc="m; thesis 0.035 lift, 0.025"
    )
    axis_tol: float = _f(
        _PAR.axis_tol, "traced", 0.0, 0.5, doc="m; thesis 0.01 lift, 0.005 approach"
    )
    drop_dist: float = _f(_PAR.drop_dist, "traced", 0.0, 0.5, lo_open=True)
    end_on_success: bool = _f(
        _PAR.end_on_success, "traced", doc="thesis: the first arrival ends the episode"
    )
    hold_steps: int = _f(
        _PAR.hold_steps, "traced", 1, 10_000, doc="held: within success_dist this long"
    )
    task: str = _f(
        _ENV.task, "static", choices=vic_env.TASKS,
        doc=vic_env.task_summary(),
    )  # fmt: skip
    hold_bonus: float = _f(
        _PAR.hold_bonus, "traced", 0.0, 1e6, doc="precision: reward per step held"
    )
    engine: str = _f(
        _ENV.engine, "static", choices=vic_env.ENGINES,
        doc="the physics engine: mjx (MJX, in the jitted program; the GPU engine) or mujoco "
        "(C MuJoCo on this machine's CPU threads, called from the jitted program)",
    )  # fmt: skip
    stiffness_cost: float = _f(
        _PAR.stiffness_cost,
        "traced",
        0.0,
        1e6,
        doc="precision: cost per step per kN/m of mean translational K",
    )


def _task_section() -> type:
    """[task]: every registered task's own settings (`TaskHooks.settings`), each declared by its
    task (default, range, meaning) and traced. A config holds only its own task's (checked by
    `_check_task_keys`); the others keep their defaults and are never written."""
    owner: dict[str, str] = {}
    specs = []
    env_fields = {f.name for f in dataclasses.fields(EnvSection)}
    for cls in vic_env.task_classes():
        for name, st in cls.settings.items():
            if name in env_fields:
                raise TypeError(f"task setting {name!r} of {cls.name}: an [env] field's name")
            if name in owner and owner[name] != cls.name:
                raise TypeError(
                    f"task setting {name!r} is declared by {owner[name]} and {cls.name}"
                )
            if name not in owner:
                owner[name] = cls.name
                doc = f"{cls.name}: {st.doc}"
                specs.append((name, float, _f(st.default, "traced", st.lo, st.hi, doc=doc)))
    return dataclasses.make_dataclass("TaskSection", specs, frozen=True)


TaskSection = _task_section()
TASK_KEYS = tuple(f.name for f in dataclasses.fields(TaskSection))  # every task's settings


@dataclasses.dataclass(frozen=True)
class TD3Section:
    lr: float = _f(3e-5, "traced", 0.0, 1.0, lo_open=True, doc="actor and critic")
    gamma: float = _f(0.9, "traced", 0.0, 1.0, hi_open=True)
    tau: float = _f(0.01, "traced", 0.0, 1.0, lo_open=True)
    explore_noise: float = _f(0.1, "traced", 0.0, 10.0)
    target_noise: float = _f(0.1, "traced", 0.0, 10.0)
    target_noise_clip: float = _f(0.2, "traced", 0.0, 10.0)
    preact_cost: float = _f(
        0.0, "traced", 0.0, 1e6,
        doc="actor loss + preact_cost mean sum (|u| - preact_bound)_+^2 over the tanh's inputs "
        "u: keeps the actor off a saturated tanh (0: plain TD3)",
    )  # fmt: skip
    preact_bound: float = _f(2.0, "traced", 0.0, 20.0, doc="tanh(2) = 0.964 of the range")
    policy_delay: int = _f(3, "static", 1, 1000)
    batch_size: int = _f(300, "static", 1, 1 << 20)
    buffer_size: int = _f(500_000, "static", 1, 1 << 28)
    warmup_steps: int = _f(300, "static", 0, 1 << 40, doc="env steps of random actions")
    updates_per_iteration: int = _f(1, "static", 0, 100_000, doc="after each step of all envs")
    reward_norm: bool = _f(True, "static")
    actor_hidden: tuple[int, ...] = _f((256, 256, 256, 256), "static", 1, 65536)
    critic_hidden: tuple[int, ...] = _f((256, 256, 256), "static", 1, 65536)
    max_grad_norm: float = _f(INF, "static", 0.0, INF, lo_open=True, doc="inf: no clipping")


@dataclasses.dataclass(frozen=True)
class TrainSection:
    seed: int = _f(0, "host", 0, 2**31 - 1)
    iterations: int = _f(450 * 50, "host", 1, 1 << 40, doc="steps of all environments")
    chunk: int = _f(50, "static", 1, 1 << 20, doc="iterations per jitted chunk")
    checkpoint_every: int = _f(10, "host", 1, 1 << 20, doc="chunks")
    eval_episodes: int = _f(256, "host", 1, 1 << 24)
    # devices a run spreads over (0: every visible one): a single run shards its environment
    # batch (learner replicated, gradients averaged); a sweep shards its members
    devices: int = _f(1, "host", 0, 4096)
    # the final evaluation's baselines on the same episodes: random actions and the best
    # constant action on a grid of baseline_grid values per axis (baseline_grid^3 rounds)
    baselines: bool = _f(True, "host")
    baseline_grid: int = _f(3, "host", 2, 11)


SECTIONS = {"env": EnvSection, "td3": TD3Section, "train": TrainSection, "task": TaskSection}


@dataclasses.dataclass(frozen=True)
class Config:
    env: EnvSection = EnvSection()
    td3: TD3Section = TD3Section()
    train: TrainSection = TrainSection()
    task: TaskSection = TaskSection()
    sweep: dict = dataclasses.field(default_factory=dict, hash=False, compare=True)

    # ---- the contract with the jitted core ------------------------------------------------
    def spec(self) -> TrainSpec:
        """Everything a program is built from (the `static` fields), hashable."""
        e, t = self.env, self.td3
        env = vic_env.EnvConfig(
            phase=e.phase,
            interface=e.interface,
            obs=e.obs,
            goal=e.goal,
            num_envs=e.num_envs,
            control_dt=e.control_dt,
            physics_dt=e.physics_dt,
            episode_steps=e.episode_steps,
            ik_iters=e.ik_iters,
            law=e.law,
            servo=e.servo,
            settle_dt=e.settle_dt,
            task=e.task,
            engine=e.engine,
        )
        td3 = TD3Config(
            obs_dim=env.obs_dim,
            act_dim=env.act_dim,
            actor_hidden=tuple(t.actor_hidden),
            critic_hidden=tuple(t.critic_hidden),
            policy_delay=t.policy_delay,
            reward_norm=t.reward_norm,
            max_grad_norm=None if math.isinf(t.max_grad_norm) else t.max_grad_norm,
        )
        return TrainSpec(
            env=env,
            td3=td3,
            batch_size=t.batch_size,
            updates_per_iteration=t.updates_per_iteration,
            buffer_size=t.buffer_size,
            warmup_steps=t.warmup_steps,
            chunk=self.train.chunk,
        )

    def hyper(self) -> Hyper:
        """Everything a program traces (the `traced` fields)."""
        e, t = self.env, self.td3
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
        # The code's law from the same fields in its units (SPEC 2b); what the config does not
        # expose (the box, the 0.01 step scale, g) is the listings' for this phase. Both
        # parameter sets are built whatever env.law is; the interface reads its own.
        base = dyn.thesis_code_params(e.phase)
        code = base._replace(
            k_high=e.k_range[1],  # symmetric (checked): K = k_high a, unless code_k_range free
            k_pd_high=e.k_range[1],
            k_floor=e.k_range[0] / e.k_range[1] if e.k_range[1] else -1.0,
            k_fixed=e.k_fixed,
            k_rot=e.k_rot,
            eps=e.xi,
            k_a=e.k_ad,
            k_a_sign=base.k_a_sign if e.k_ad_sign == "as_written" else 1.0,
            m_d=e.m_d,
            t=e.control_dt,  # the move time; the env reads it from its static config
            step_clip=e.d_max,
        )
        env = vic_env.EnvParams(
            law=law,
            code=code,
            payload_comp=e.payload_comp,
            mass_low=e.mass_range[0],
            mass_high=e.mass_range[1],
            success_dist=e.success_dist,
            measure_offset=tuple(e.measure_offset),
            axis_tol=e.axis_tol,
            drop_dist=e.drop_dist,
            controller=dyn.CONTROLLERS.index(e.controller),
            end_on_success=e.end_on_success,
            hold_steps=e.hold_steps,
            hold_bonus=e.hold_bonus,
            stiffness_cost=e.stiffness_cost,
            task=self.task_params(),
        )
        td3 = TD3Hparams(
            actor_lr=t.lr,
            critic_lr=t.lr,
            gamma=t.gamma,
            tau=t.tau,
            target_noise=t.target_noise,
            target_noise_clip=t.target_noise_clip,
            explore_noise=t.explore_noise,
            preact_cost=t.preact_cost,
            preact_bound=t.preact_bound,
        )
        return Hyper(td3=td3, env=env)

    def task_params(self):
        """The chosen task's own settings as its pytree (`EnvParams.task`; a task without
        settings of its own has EnvParams' default, (), so both build one program)."""
        cls = vic_env.task_class(self.env.phase, self.env.task)
        return cls.own_params(**{name: getattr(self.task, name) for name in cls.settings})

    def host(self, *, seed: bool = True) -> tuple:
        """The `host` fields as (key, value) pairs (without the seed if seed=False)."""
        return tuple((k, v) for k, v in values(self, "host") if seed or k != "train.seed")


def fields() -> dict[str, dataclasses.Field]:
    """Every config field by its "section.key" name."""
    return {f"{s}.{f.name}": f for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)}


def keys(role: str) -> tuple[str, ...]:
    """The "section.key" names of one role."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    return tuple(k for k, f in fields().items() if f.metadata["role"] == role)


def get(cfg: Config, key: str) -> Any:
    section, name = key.split(".")
    return getattr(getattr(cfg, section), name)


def values(cfg: Config, role: str) -> tuple:
    return tuple((k, get(cfg, k)) for k in keys(role))


def choices(key: str):
    """The allowed names of a field that takes names (None for numeric fields)."""
    return fields()[key].metadata["choices"]


# ---- validation: one validator per rule ---------------------------------------------------------
def _fmt_range(m) -> str:
    lo = "(" if m["lo_open"] else "["
    hi = ")" if m["hi_open"] else "]"
    return f"{lo}{m['lo']:g}, {m['hi']:g}{hi}"


def _in_range(v, m) -> bool:
    if m["lo"] is not None and (v < m["lo"] or (m["lo_open"] and v == m["lo"])):
        return False
    return not (m["hi"] is not None and (v > m["hi"] or (m["hi_open"] and v == m["hi"])))


def _coerce(field: str, value: Any, typ: Any) -> Any:
    """Checks a TOML value against a field's type; ints are accepted for floats."""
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
        if math.isnan(value):
            raise ConfigError(f"{field} must be a number, got nan")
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


def _check_field(key: str, f: dataclasses.Field, v: Any) -> None:
    """A field's own rule: its choices, or its range (for every entry of a list), and
    finiteness unless its range reaches infinity."""
    m = f.metadata
    if m["choices"] is not None:
        if v not in m["choices"]:
            raise ConfigError(f"{key} must be one of {list(m['choices'])}, got {v!r}")
        return
    entries = v if isinstance(v, tuple) else (v,)
    for x in entries:
        if isinstance(x, bool):
            continue
        if isinstance(x, float) and math.isinf(x) and m["hi"] != INF:
            raise ConfigError(f"{key} must be finite, got {v!r}")
        if m["lo"] is not None and not _in_range(x, m):
            raise ConfigError(f"{key} must lie in {_fmt_range(m)}, got {v!r}")


def _check_rules(cfg: Config) -> None:
    """The rules that tie fields together, each written once."""
    e, t = cfg.env, cfg.td3
    try:
        vic_env.check_mass_range(*e.mass_range)
        vic_env.check_config(cfg.spec().env)
        task = vic_env.task_class(e.phase, e.task)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if not e.k_range[0] <= e.k_range[1]:
        raise ConfigError(
            f"env.k_range must be [low, high] with low <= high, got {list(e.k_range)}"
        )
    if e.law == "thesis_code":
        _check_code_stiffness(e)
    if task.runs_to_time_limit and e.end_on_success:
        raise ConfigError(
            f"env.end_on_success must be false with env.task = {e.task!r} (its episode is held "
            f"to its time limit)"
        )
    if e.payload_comp > 0.0 and e.interface != "admittance":
        raise ConfigError(
            f"env.payload_comp ({e.payload_comp:g}) is the joint servos' payload feedforward and "
            f"needs env.interface = 'admittance', got {e.interface!r}"
        )
    if t.batch_size > t.buffer_size:
        raise ConfigError(
            f"td3.batch_size ({t.batch_size}) must not exceed td3.buffer_size ({t.buffer_size})"
        )
    if e.num_envs > t.buffer_size:
        raise ConfigError(
            f"env.num_envs ({e.num_envs}) must not exceed td3.buffer_size ({t.buffer_size})"
        )


def _check_code_stiffness(e: EnvSection) -> None:
    """Under env.law = "thesis_code" K is per cm and the learned range symmetric (the code's
    K = k a) unless env.code_k_range = "free"; a value past CODE_K_LIMIT is N/m meant for the
    text law."""
    lo, hi = e.k_range
    if e.code_k_range == "symmetric" and lo != -hi:
        raise ConfigError(
            f"env.k_range must be symmetric, [-k, k], under env.law = 'thesis_code' (the code's "
            f"K = k a), got {list(e.k_range)}; env.code_k_range = 'free' departs from the code"
        )
    if e.code_k_range == "free" and not -hi <= lo < hi:
        raise ConfigError(
            f"env.k_range must be [low, high] with -high <= low < high under env.code_k_range "
            f"= 'free', got {list(e.k_range)}"
        )
    for key, v in (("env.k_range", hi), ("env.k_fixed", e.k_fixed), ("env.k_ad", e.k_ad)):
        if abs(v) > CODE_K_LIMIT:
            raise ConfigError(
                f"{key} is per cm under env.law = 'thesis_code' (the code's: k_range +-12 lift, "
                f"+-6 approach, +-60 pd lift; k_fixed 4.8; k_ad 1) and must lie within "
                f"+-{CODE_K_LIMIT:g}, got {v:g} (N/m would be the thesis_text law's unit)"
            )


def _task_keys(env: EnvSection) -> tuple[str, ...]:
    """The [task] keys a config of env.phase / env.task may hold: its task's settings."""
    try:
        return tuple(vic_env.task_class(env.phase, env.task).settings)
    except ValueError:
        return ()  # env.task itself is wrong: _check_rules names it


def _check_task_keys(cfg: Config, given) -> None:
    """[task] holds the chosen task's own settings only (another task's would be read by no
    step: a setting that silently does nothing)."""
    own = _task_keys(cfg.env)
    for key in given:
        if key not in own:
            allowed = ", ".join(own) or "none"
            raise ConfigError(
                f"task.{key} is not a setting of env.task = {cfg.env.task!r} (its [task] "
                f"settings: {allowed})"
            )


def validate(cfg: Config) -> Config:
    for key, f in fields().items():
        _check_field(key, f, get(cfg, key))
    _check_rules(cfg)
    return cfg


def _section(name: str, cls, raw: dict) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"[{name}] must be a table, got {raw!r}")
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    out = {}
    for key, value in raw.items():
        if key not in hints:
            raise ConfigError(f"unknown key {name}.{key} (allowed: {', '.join(known)})")
        out[key] = _coerce(f"{name}.{key}", value, hints[key])
    return cls(**out)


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
            allowed = ", ".join([*SECTIONS, "sweep"])
            raise ConfigError(f"unknown section [{name}] (allowed: {allowed})")
    sections = {n: _section(n, cls, raw.get(n, {})) for n, cls in SECTIONS.items()}
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ConfigError("[sweep] must be a table")
    cfg = validate(Config(**sections, sweep=sweep))
    _check_task_keys(cfg, raw.get("task", {}))
    return cfg


def _written(cfg: Config, name: str) -> dict:
    """Section `name` of cfg as a plain table: every field, [task] only its task's own."""
    obj = getattr(cfg, name)
    keep = _task_keys(cfg.env) if name == "task" else [f.name for f in dataclasses.fields(obj)]
    return {k: getattr(obj, k) for k in keep}


def as_raw(cfg: Config) -> dict:
    """The [env], [td3], [train], [task] sections as plain TOML-like tables (for from_dict)."""
    return {
        n: {k: list(v) if isinstance(v, tuple) else v for k, v in _written(cfg, n).items()}
        for n in SECTIONS
    }


def with_values(cfg: Config, settings: dict[str, Any]) -> Config:
    """cfg with "section.key" = value settings applied and validated (cfg is not changed)."""
    return from_dict(as_raw(cfg), [f"{k}={toml_value(v)}" for k, v in settings.items()])


def for_judging(trained: Config, overrides: typing.Sequence[str]) -> Config:
    """The config a trained policy is judged under: `trained` with `--set env.key=value`
    overrides of the episodes (masses, goal, engine, tolerances, ...), validated as any config.
    Refuses, naming the field, a section other than [env] and [task] (training settings mean
    nothing to a trained policy) and a new value of a `contract` field (what the policy
    observes or what its action means: another observation or stiffness map is another
    policy)."""
    raw = as_raw(trained)
    for text in overrides:
        section, key, value = parse_override(text)
        if section not in ("env", "task"):
            raise ConfigError(
                f"{section}.{key}: a trained policy is judged with [env] and [task] fields only"
            )
        field = fields().get(f"{section}.{key}")
        if field is None:
            continue  # from_dict names it with the allowed keys
        if field.metadata["contract"]:
            was = raw[section][key]
            new = list(value) if isinstance(value, list | tuple) else value
            if new != was:
                raise ConfigError(
                    f"{section}.{key} = {toml_value(value)}: the policy was trained with "
                    f"{toml_value(was)}, and {section}.{key} is part of what it observes or "
                    f"what its action means (judge with the trained value)"
                )
    return from_dict(raw, overrides)


def load(path: str | Path, overrides: typing.Sequence[str] = ()) -> Config:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from None
    return from_dict(raw, overrides)


def same(text: str, cfg: Config) -> bool:
    """Whether `text`, a resolved config as `to_toml` wrote it, is cfg. Read back rather than
    compared as text, so a record written before a field was added (the field then takes its
    default) still counts as the same config while the default is what cfg has."""
    try:
        return from_dict(tomllib.loads(text)) == cfg
    except (ConfigError, tomllib.TOMLDecodeError):
        return False


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml_key(k: str) -> str:
    """A bare key where TOML allows one; quoted otherwise ("td3.lr" must not become a table)."""
    bare = k and all(c.isalnum() or c in "_-" for c in k)
    return k if bare else toml_value(k)


def to_toml(cfg: Config) -> str:
    """The resolved config (every field, defaults included) as TOML that `load` reads back."""
    out = []
    for name in SECTIONS:
        table = _written(cfg, name)
        if not table:
            continue  # a task without settings of its own has no [task]
        out.append(f"[{name}]")
        out += [f"{k} = {toml_value(v)}" for k, v in table.items()]
        out.append("")
    if cfg.sweep:
        out.append("[sweep]")
        for k, v in cfg.sweep.items():
            out.append(f"{_toml_key(k)} = {toml_value(v)}")
        out.append("")
    return "\n".join(out)
