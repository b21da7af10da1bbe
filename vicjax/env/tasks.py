"""The tasks: what an episode of the UR5 environment is (SPEC section 3).

Owns how an episode starts (the cube's spawn box, the start pose, the goal), when the cube
counts as dropped, what the arm carries, and the rewards: the thesis's (`thesis_reward`,
thesis 3.3 / 4.2) and the precision lift's (`precision_reward`, three named terms). A task is a
small strategy object chosen once, when the environment is created (`make_task`); the
environment's step never tests its name.

Each task class also declares what the configuration, the trainer and the comparison ask of it
(`name` and `phase`, the env.task and env.phase it answers to; `judged_by`, the metrics a
baseline is chosen by, in order; `runs_to_time_limit`; `comparison`, the baselines a sweep's
members are judged against), so nothing outside this module tests a task's name. A task's
own traced settings (`settings`: each one's default, range and meaning) are declared by the task
alone: the config reads them as its [task] section and the step finds them in `EnvParams.task`
(the task's `Params`). `_REGISTRY` is the one registry: a new task is its class (in a module of
its own, e.g. `vicjax.env.place`) and a line there.
"""

from __future__ import annotations

import collections
import dataclasses
import importlib
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from vicjax import dynamics as dyn
from vicjax import kinematics
from vicjax.env import arm
from vicjax.env.arm import Rig
from vicjax.env.types import EnvConfig, EnvParams, Physics

CUBE_SPAWN_LOW = (0.35, -0.15)
CUBE_SPAWN_HIGH = (0.60, 0.15)
THESIS_LIFT_GOAL_XY = (0.45, 0.11)
LIFT_HEIGHT = 0.22  # m above the grasp point (thesis)
# Approach start poses and random lift goals: the upper part of the workspace.
UPPER_LOW = (0.35, -0.15, 0.20)
UPPER_HIGH = (0.60, 0.15, 0.40)


def uniform(key, lo, hi, dtype):
    """A point drawn uniformly from the box [lo, hi]."""
    return jax.random.uniform(
        key, (len(lo),), dtype, minval=jnp.asarray(lo, dtype), maxval=jnp.asarray(hi, dtype)
    )


class Start(NamedTuple):
    qpos: jax.Array
    q_arm: jax.Array  # (6,) the arm's joint angles in qpos
    goal: jax.Array  # (3,)
    finger_ctrl: jax.Array  # the finger servos' target (0: closed, squeezing)
    grasp_z: jax.Array  # m, the TCP's height at the grasp (EnvState.grasp_z)


class Setting(NamedTuple):
    """One of a task's own traced settings, declared once: its default, its allowed range
    [lo, hi] and what it means (the config's `task.<name>` field, `EnvParams.task.<name>`)."""

    default: float
    lo: float
    hi: float
    doc: str


def settings_params(name: str, settings: dict[str, Setting]) -> type:
    """The NamedTuple (a pytree, so a sweep may vmap it) holding a task's `settings` in
    `EnvParams.task`, each defaulting to its declared default."""
    defaults = tuple(s.default for s in settings.values())
    return collections.namedtuple(name, tuple(settings), defaults=defaults)


class TaskHooks:
    """What a task may change of an episode beyond its start and reward, as the lifts and the
    approach have it: the scene as written, no settings of its own, x_d = the goal throughout,
    the fingers left alone, no contact measured, "held" within success_dist of x_d. A task
    overrides what is its own (`vicjax.env.place`)."""

    # the task's own parts of the scene (`robot.load(additions=...)`); None: the scene as written
    additions: ClassVar = None
    # the task's own traced settings (the config's [task] section) and their pytree; none
    # here (EnvParams.task keeps its default, ())
    settings: ClassVar[dict[str, Setting]] = {}
    Params: ClassVar = None

    @classmethod
    def own_params(cls, **values):
        """`EnvParams.task` for this task: its settings (the declared default where `values`
        names none) as its Params, or () for a task without settings of its own."""
        return cls.Params(**values) if cls.settings else ()

    @staticmethod
    def setpoint(goal, t, params: EnvParams):
        """The law's x_d at step t: the goal throughout."""
        return goal

    @staticmethod
    def fingers(env: Rig, d: Physics, t) -> Physics:
        """The world before step t's law: the fingers as they are."""
        return d

    @staticmethod
    def contact(env: Rig, d: Physics, mass):
        """N the task measures of contact over the step (none: 0)."""
        return jnp.zeros((), d.qpos.dtype)

    @staticmethod
    def within(env: Rig, d: Physics, goal, diff, t, peak_force, params: EnvParams):
        """Step t counts towards "held": the TCP within success_dist of x_d (`peak_force`, the
        largest `contact` of the episode so far, is for a task that limits it)."""
        return jnp.linalg.norm(diff) <= params.success_dist


@dataclasses.dataclass(frozen=True, eq=False)
class LiftTask(TaskHooks):
    """The cube starts grasped on the table; the goal is above it (thesis-fixed or random)."""

    goal_mode: str
    name: ClassVar[str] = "thesis"  # env.task
    phase: ClassVar[str] = "lift"  # env.phase
    # what env.task = name means, in a line (the config's doc of env.task joins them)
    summary: ClassVar[str] = "the thesis's reward and success"
    # a baseline's score, in order: the thesis's success, then held, then return
    judged_by: ClassVar[tuple[str, ...]] = ("success", "held", "reward")
    # the episode must run to its time limit (env.end_on_success = false)
    runs_to_time_limit: ClassVar[bool] = False
    # a sweep's baselines (train.baselines): "thesis" (`judging.baselines`: random, exploring,
    # the best constant) or "return" (`vicjax.compare`: constants, per-mass oracle, fixed, random)
    comparison: ClassVar[str] = "thesis"

    @classmethod
    def from_config(cls, cfg: EnvConfig):
        return cls(cfg.goal)

    def start(self, env: Rig, keys, cube, dtype) -> Start:
        q, qpos = arm.grasped(env.robot, cube, env.cfg.reset_ik_iters)
        # the grasp reached by IK, not the sampled point, is where the cube really sits
        cube = qpos[env.robot.cube_qpos[:3]]
        if self.goal_mode == "thesis":
            goal = jnp.array([*THESIS_LIFT_GOAL_XY, 0.0], dtype).at[2].set(cube[2] + LIFT_HEIGHT)
        else:
            goal = uniform(keys.goal, UPPER_LOW, UPPER_HIGH, dtype)
        return Start(qpos, q, goal, jnp.zeros((), dtype), cube[2])

    def dropped(self, env: Rig, d: Physics, tcp, t, params: EnvParams):
        off = jnp.linalg.norm(d.qpos[env.robot.cube_qpos[:3]] - tcp)
        return ~(off <= params.drop_dist)

    @staticmethod
    def payload(mass):
        return mass  # the arm carries the cube

    @staticmethod
    def reward(diff, arrived, near, stiffness, force, params: EnvParams):
        return thesis_reward(diff, arrived, params)


@dataclasses.dataclass(frozen=True, eq=False)
class PrecisionLiftTask(LiftTask):
    """The precision lift: the thesis's lift start and goal, but the episode runs to its time
    limit (env.end_on_success = false, checked by the config) and its reward is
    `precision_reward`: distance, a bonus for every step held within success_dist, and a cost
    on the stiffness used. Its success is the "held" one (StepMetrics.held)."""

    name: ClassVar[str] = "precision"
    summary: ClassVar[str] = (
        "the precision lift (held within success_dist to the end, a bonus per step held, a "
        "cost per kN/m of stiffness)"
    )
    judged_by: ClassVar[tuple[str, ...]] = ("reward",)  # its return pays for holding and for K
    runs_to_time_limit: ClassVar[bool] = True
    comparison: ClassVar[str] = "return"

    @staticmethod
    def reward(diff, arrived, near, stiffness, force, params: EnvParams):
        return precision_reward(diff, near, stiffness, params)


@dataclasses.dataclass(frozen=True, eq=False)
class ApproachTask(TaskHooks):
    """The open gripper starts above the table; the goal is the cube's grasp point."""

    name: ClassVar[str] = "thesis"
    phase: ClassVar[str] = "approach"
    summary: ClassVar[str] = LiftTask.summary
    judged_by: ClassVar[tuple[str, ...]] = ("success", "held", "reward")
    runs_to_time_limit: ClassVar[bool] = False
    comparison: ClassVar[str] = "thesis"

    @classmethod
    def from_config(cls, cfg: EnvConfig):
        return cls()

    def start(self, env: Rig, keys, cube, dtype) -> Start:
        r = env.robot
        start = uniform(keys.start, UPPER_LOW, UPPER_HIGH, dtype)
        q_home = jnp.asarray(kinematics.Q_HOME, dtype)
        q = dyn.ik_dls(
            kinematics.tcp_kinematics, q_home, start, arm.grasp_rotation(dtype),
            env.cfg.reset_ik_iters,
        )  # fmt: skip
        qpos = jnp.asarray(r.mj_model.qpos0, dtype).at[r.arm_qpos].set(q)
        qpos = qpos.at[r.finger_qpos].set(r.finger_open)
        qpos = qpos.at[r.cube_qpos].set(jnp.concatenate([cube, jnp.array([1.0, 0, 0, 0], dtype)]))
        return Start(qpos, q, cube, jnp.asarray(r.finger_open, dtype), cube[2])

    def dropped(self, env: Rig, d: Physics, tcp, t, params: EnvParams):
        return jnp.zeros((), bool)

    @staticmethod
    def payload(mass):
        return jnp.zeros_like(mass)  # the open gripper carries nothing

    @staticmethod
    def reward(diff, arrived, near, stiffness, force, params: EnvParams):
        return thesis_reward(diff, arrived, params)


def thesis_reward(diff, success, params: EnvParams):
    """Thesis section 3.3 / 4.2: -100 |x_d - p| every step; on success (the first arrival
    within success_dist) +2000, and +200 for each of x and y within the axis tolerance.
    diff = x_d - p (3,)."""
    bonus = (
        params.success_bonus
        + params.axis_bonus * (jnp.abs(diff[0]) < params.axis_tol)
        + params.axis_bonus * (jnp.abs(diff[1]) < params.axis_tol)
    )
    return -params.dist_scale * jnp.linalg.norm(diff) + jnp.where(success, bonus, 0.0)


def precision_reward(diff, near, stiffness, params: EnvParams):
    """The precision lift's reward per step (env.task = "precision"), three named terms:
    distance -dist_scale |x_d - p| (the thesis's), hold +hold_bonus while within success_dist,
    and stiffness -stiffness_cost mean(|k_x|, |k_y|, |k_z|) / (1 kN/m): compliance is paid for, as
    in variable-impedance learning since Buchli et al. (2011), so the cheapest stiffness that
    holds the cube (about m g / success_dist in z under the torque interface) depends on the
    mass. diff = x_d - p (3,), stiffness (3,) N/m."""
    return (
        -params.dist_scale * jnp.linalg.norm(diff)
        + params.hold_bonus * near
        - params.stiffness_cost * jnp.mean(jnp.abs(stiffness)) / 1000.0
    )


# The one registry of tasks: (env.phase, env.task) -> its class, or "module:Class" for a task
# in a module of its own (imported when first asked for, as the engines are; such a module
# builds on this one, which therefore cannot import it first).
_REGISTRY = {
    ("approach", "thesis"): ApproachTask,
    ("lift", "thesis"): LiftTask,
    ("lift", "precision"): PrecisionLiftTask,
    ("lift", "place"): "vicjax.env.place:PlaceTask",
}
TASKS = tuple(dict.fromkeys(name for _, name in _REGISTRY))  # env.task's choices


def _resolve(entry):
    if isinstance(entry, str):
        module, _, name = entry.partition(":")
        return getattr(importlib.import_module(module), name)
    return entry


def task_summary() -> str:
    """Every env.task's meaning, from its classes' `summary` (the config's doc of env.task)."""
    said = {}
    for cls in task_classes():
        if not getattr(cls, "summary", ""):
            raise TypeError(f"task {cls.__name__} ({cls.phase}, {cls.name}) declares no summary")
        said.setdefault(cls.name, cls.summary)
    return "; ".join(f"{name}: {line}" for name, line in said.items())


def task_classes() -> tuple:
    """Every registered task class, in the registry's order."""
    return tuple(_resolve(c) for c in _REGISTRY.values())


def task_class(phase: str, task: str):
    """The task class for env.phase and env.task (ValueError naming the field otherwise)."""
    if (phase, task) in _REGISTRY:
        cls = _resolve(_REGISTRY[phase, task])
        assert (cls.phase, cls.name) == (phase, task), (cls, phase, task)
        return cls
    if task not in TASKS:
        raise ValueError(f"env.task must be one of {list(TASKS)}, got {task!r}")
    phases = " or ".join(repr(ph) for ph, name in _REGISTRY if name == task)
    raise ValueError(f"env.task = {task!r} needs env.phase = {phases}, got {phase!r}")


def make_task(cfg: EnvConfig):
    """The task `cfg` asks for."""
    return task_class(cfg.phase, cfg.task).from_config(cfg)
