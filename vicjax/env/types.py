"""The environment's contract: its static configuration, its traced parameters, its state and
metrics, and the rules that tie configuration fields together (SPEC section 3).

Owns `EnvConfig` (static: shapes, counts, names; a change recompiles), `EnvParams` (floats and
the controller's index, all traceable), `EnvState` (one environment, or a batch along a leading
axis) with the world's `Physics`, `StepMetrics`, `Frame`, the named choices, the workspace box
and the validators `check_config` and `check_mass_range`. Nothing here steps physics.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax

from vicjax import dynamics as dyn
from vicjax import robot

PHASES = dyn.PHASES  # ("approach", "lift"): where the episode starts and what it reaches
# "rich_error" is "rich" with the goal error x_d - p in centimetres, clipped to +-ERROR_CLIP:
# near the goal that error is the signal that reveals a carried mass (its sag under a known
# K, 2-3 mm per kg at the precision lift's K), which the scaled positions carry only as
# differences of 0.01 between two inputs; in centimetres it is of order one.
OBS_MODES = ("thesis", "rich", "rich_error")
ERROR_UNIT = 0.01  # m
ERROR_CLIP = 5.0  # units
GOAL_MODES = ("thesis", "random")
WORKSPACE_LOW = (0.30, -0.22, 0.02)
WORKSPACE_HIGH = (0.70, 0.22, 0.47)
MAX_JOINT_SPEED = 100.0  # rad/s; beyond it the simulation has diverged
MASS_LIMIT = robot.MAX_CUBE_MASS  # kg; the gripper's friction margin is sized for 4 kg
LAWS = dyn.LAWS  # ("thesis_text", "thesis_code")
SERVOS = robot.SERVOS  # ("plain", "gravcomp")


class Physics(NamedTuple):
    """One world's state between control steps: with the scene's warm start disabled and no
    activations, all an engine needs to go on."""

    qpos: jax.Array  # (nq,)
    qvel: jax.Array  # (nv,)
    ctrl: jax.Array  # (nu,) the controls last applied (the finger servos' targets among them)
    # (nsensordata,) each of the scene's sensors at its largest over the engine's last call (a
    # control period); None in a scene without sensors (a task adds them: `Task.additions`).
    # An output only: no engine reads it to go on.
    sensed: Any = None


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Static environment settings: changing one recompiles. Values are checked by the
    config module before anything is built; `UR5Env.create` checks the facts that involve
    several fields (`check_config`)."""

    phase: str = "lift"
    interface: str = "admittance"
    obs: str = "thesis"
    goal: str = "thesis"
    num_envs: int = 16
    # s, the move time: the law's dt (Eq. 3.3's, the code's t) and the servo ramp's duration
    # (admittance), or the period of the per-physics-step torque law; thesis 0.2 lift, 0.5
    control_dt: float = 0.2
    physics_dt: float = 0.002  # s
    episode_steps: int = 50
    ik_iters: int = 8  # DLS iterations per control step (admittance interface)
    reset_ik_iters: int = 30  # from q_home to an episode's start pose
    law: str = "thesis_text"  # the admittance law: the thesis's text (SPEC 2) or code (SPEC 2b)
    servo: str = "plain"  # the arm's joint position servos (robot.SERVOS)
    settle_dt: float = 0.0  # s the joint target is held at q_c after the move (admittance)
    task: str = "thesis"  # what an episode asks (tasks.TASKS): the thesis's, or the precision lift
    engine: str = "mjx"  # the physics engine (engines.ENGINES): MJX, or C MuJoCo on the CPU

    @property
    def time_observed(self) -> bool:
        """The observation carries the time (rich: the elapsed fraction of the episode). Then
        the time limit is part of the task and ends it as a termination (the value of the
        last step is exact, Pardo et al. 2018); without time it is a truncation that the
        learner bootstraps through."""
        return self.obs != "thesis"  # rich and rich_error

    @property
    def substeps(self) -> int:
        """Physics steps of the move (control_dt)."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def settle_substeps(self) -> int:
        """Physics steps of the settle (settle_dt) that follow the move."""
        return int(round(self.settle_dt / self.physics_dt))

    @property
    def period(self) -> float:
        """s of simulated time per control step: the move, then the settle."""
        return (self.substeps + self.settle_substeps) * self.physics_dt

    @property
    def obs_dim(self) -> int:
        return {"thesis": 6, "rich": 13, "rich_error": 16}[self.obs]

    @property
    def act_dim(self) -> int:
        return 3


def check_config(cfg: EnvConfig) -> None:
    """The rules that tie several fields together (each field's own range and choices are
    declared with it, in `vicjax.config`). ValueError naming the field."""
    for field, value, allowed in (
        ("env.phase", cfg.phase, PHASES),
        ("env.interface", cfg.interface, robot.INTERFACES),
        ("env.obs", cfg.obs, OBS_MODES),
        ("env.goal", cfg.goal, GOAL_MODES),
        ("env.law", cfg.law, LAWS),
        ("env.servo", cfg.servo, SERVOS),
    ):
        if value not in allowed:
            raise ValueError(f"{field} must be one of {list(allowed)}, got {value!r}")
    for field, dt, least in (
        ("env.control_dt", cfg.control_dt, 1),
        ("env.settle_dt", cfg.settle_dt, 0),
    ):
        ratio = dt / cfg.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < least:
            raise ValueError(
                f"{field} ({dt} s) must be a whole number of physics steps of "
                f"env.physics_dt ({cfg.physics_dt} s); {ratio:.6g} is not an integer"
                + (" >= 1" if least else "")
            )
    if cfg.interface != "admittance":
        # the torque law is one law, applied at every physics step: no servo, no settle
        for field, value, default in (
            ("env.law", cfg.law, "thesis_text"),
            ("env.servo", cfg.servo, "plain"),
            ("env.settle_dt", cfg.settle_dt, 0.0),
        ):
            if value != default:
                raise ValueError(
                    f"{field} = {value!r} needs env.interface = 'admittance' (the joint position "
                    f"servos), got env.interface = {cfg.interface!r}; the torque interface takes "
                    f"{field} = {default!r}"
                )


def check_mass_range(lo: float, hi: float) -> None:
    """The one validator of a cube-mass range (ValueError naming env.mass_range)."""
    if not (math.isfinite(lo + hi) and 0.0 < lo <= hi <= MASS_LIMIT):
        raise ValueError(
            f"env.mass_range must satisfy 0 < low <= high <= {MASS_LIMIT:g} kg, "
            f"got [{lo:g}, {hi:g}]"
        )


class EnvParams(NamedTuple):
    """Floats of the environment and the controller's index; every leaf may be traced (a
    sweep vmaps over them), so vic, fixed and pd share one compiled program."""

    law: dyn.LawParams = dyn.LawParams()
    # The thesis code's law (env.law = "thesis_code", SPEC 2b), in the code's units (K, K_a
    # per cm): build it from dyn.thesis_code_params(phase) for the environment's phase
    # (Config.hyper() does, with the env section's k_range, k_fixed, xi, k_ad, m_d, d_max).
    # Its `t` is not read: the move time is the static env.control_dt, so the law's t and the
    # servo ramp's duration cannot disagree.
    code: dyn.ThesisCodeParams = dyn.thesis_code_params("lift")
    # Fraction of the carried cube's weight that the servos feed forward (a UR controller's
    # payload setting; 1: the episode's true mass): the joint target is offset by
    # kp^-1 J_p(q_c)^T (c m g e_z), J_p the TCP's translational Jacobian. Admittance only;
    # nothing is carried in the approach, so it acts in the lift alone.
    payload_comp: float = 0.0
    mass_low: float = 1.0  # kg
    mass_high: float = 4.0  # kg
    success_dist: float = 0.035  # m; thesis: 0.025 approach, 0.035 lift
    axis_tol: float = 0.01  # m; thesis: 0.005 approach, 0.01 lift
    dist_scale: float = 100.0  # reward per metre of distance, every step
    success_bonus: float = 2000.0
    axis_bonus: float = 200.0
    drop_dist: float = 0.03  # m; cube centre farther than this from the TCP: dropped
    controller: Any = 0  # int32 index into dynamics.CONTROLLERS (traced)
    # The thesis ends an episode when the TCP first comes within success_dist (its success:
    # "passed within d_t"). With end_on_success off the episode runs to its time limit and
    # the stricter "held" success can tell a hold from a pass-through.
    end_on_success: Any = True
    hold_steps: Any = 5  # held: within success_dist at the last step and the hold_steps before
    # The point the policy observes, the reward pays and success and held judge, from the TCP
    # (m, world axes); the law drives the TCP whatever it is. The thesis's lift code reads its
    # success at a finger link 5.6 cm above the point its law drives (SPEC 2b;
    # benchmarks/finger_link.py derives it): (0, 0, 0.056) is that lift as its code measured.
    measure_offset: Any = (0.0, 0.0, 0.0)
    # The precision lift's reward (env.task = "precision"): hold_bonus per step within
    # success_dist, minus stiffness_cost per step per kN/m of the mean translational K
    hold_bonus: float = 10.0
    stiffness_cost: float = 1.0
    # The task's own settings (its `Params`, declared by the task: `TaskHooks.settings`); a
    # task without settings of its own reads nothing here
    task: Any = ()


class StepMetrics(NamedTuple):
    success: jax.Array  # bool: the thesis's success, within success_dist at some step so far
    dist: jax.Array  # (3,) |x_d - p| per axis, m
    dropped: jax.Array  # bool
    diverged: jax.Array  # bool
    mass: jax.Array  # kg, the episode's cube mass
    done: jax.Array  # bool: terminated or truncated at this step
    episode_return: jax.Array  # the episode's return up to and including this step
    episode_length: jax.Array  # its length in steps so far
    # "held": the task's `within` now and for the last hold_steps steps (read it at the end;
    # the lifts: within success_dist of x_d)
    held: jax.Array = False
    overshoot: jax.Array = 0.0  # m, farthest the TCP went past the goal along start -> goal
    settle_steps: jax.Array = 0  # steps before the current run within success_dist began
    # N, the largest contact force the task measures so far this episode (the place task: the
    # table's push on the cube beyond its weight); 0 for a task that measures none
    peak_force: jax.Array = 0.0


class EnvState(NamedTuple):
    """One environment (or a batch along a leading axis of every leaf)."""

    data: Physics  # the world's qpos, qvel and ctrl: all any engine needs to go on
    key: jax.Array  # PRNG key for the next reset
    mass: jax.Array  # cube mass (never observed)
    goal: jax.Array  # (3,)
    prev_action: jax.Array  # (3,)
    t: jax.Array  # int32 steps taken in the current episode
    ret: jax.Array  # return so far of the current episode
    obs: jax.Array  # (obs_dim,) observation of the current state (after any reset)
    reward: jax.Array  # reward of the last step
    terminated: jax.Array  # bool: success, dropped or diverged (no bootstrap)
    truncated: jax.Array  # bool: time limit (bootstrap through it)
    final_obs: jax.Array  # observation the last step reached, before any reset
    metrics: StepMetrics
    # episode accumulators (metrics only report them: after a reset, metrics still describe
    # the step that ended the last episode, these already belong to the new one)
    reached: jax.Array = False  # within success_dist at some step of this episode
    streak: jax.Array = 0  # int32 consecutive steps within success_dist, up to now
    overshoot: jax.Array = 0.0  # m, farthest past the goal along `heading` so far
    heading: jax.Array = 0.0  # (3,) unit vector from the start TCP position to the goal
    # m, the TCP's height at the episode's grasp (lift: where the cube was grasped; approach:
    # the cube's grasp point): the thesis code's box is relative to it (SPEC 2b)
    grasp_z: jax.Array = 0.0
    peak_force: jax.Array = 0.0  # N, the task's contact force at its largest so far


class Frame(NamedTuple):
    """What a rollout records of one environment at one step (for plots and videos)."""

    pos: jax.Array  # (3,) the measured point (the TCP + EnvParams.measure_offset), m
    dist: jax.Array  # (3,) |x_d - p| per axis, m
    stiffness: jax.Array  # (3,) translational stiffness the action chose, N/m
    qpos: jax.Array  # (nq,) the whole scene's joint positions (to replay and render)
