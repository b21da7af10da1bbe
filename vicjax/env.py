"""The UR5 pick environment on MJX (SPEC section 3), gymnax-style: pure single-environment
transitions, and a thin batched wrapper that adds the time limit and automatic resets.

Owns: episode sampling (cube mass, cube position, start pose, goal), the per-control-step
pipeline that turns MJX state into the control law's inputs and the law's output into actuator
commands, observations, the thesis reward with its bonuses, success / dropped / diverged
termination, and per-step metrics. This is the only module that reads MJX state for the law.

API (all pure, all jittable):
- `UR5Env.reset_env(key, params) -> EnvState` and `UR5Env.step_env(state, action, params) ->
  EnvState` act on ONE environment; `step_env` is the transition alone (physics, reward,
  termination), with no time limit and no reset, so a library that owns those (Brax's
  wrappers) can wrap it.
- `Environment.reset` / `.step` / `.transition` act on a batch (a leading axis of every
  array): `step` is `step_env` plus the time limit (a truncation, never a termination) and
  the reset of finished environments; `transition` is a batched `step_env`.

The task (approach or lift) and the interface are chosen once, when the environment is
created, as two small strategy objects; `step_env` never tests their names. The interfaces are
the thesis text's admittance law (SPEC section 2, `law = "thesis_text"`), the thesis code's
(SPEC 2b, `law = "thesis_code"`), both through the joint position servos, and the torque
interface. `EnvConfig` is static (shapes, counts, names); `EnvParams` holds floats and the
controller index, all of which may be traced, so one program serves a sweep over them.

Timing of a control step (admittance interfaces): the law runs on the state read at the start
of the step; the servos' joint target then moves linearly from the measured q to the IK
solution q_c over the move time `control_dt` (the law's dt, the code's trajectory duration t),
and is held at q_c for `settle_dt` more, so the control period is control_dt + settle_dt
(`EnvConfig.period`); both are whole physics steps. SPEC 2b: the code published a trajectory
lasting t and slept 0.5 s from that moment before it read the next state, so its arm had
settled; by its listing that is settle = 0.5 s - t (0.3 s lift, 0 approach), which is what
experiments/thesis_code uses. The torque interface has no servo to settle: its period is
control_dt.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from vicjax import dynamics as dyn
from vicjax import kinematics, robot
from vicjax._mjx import mjx

TASKS = dyn.PHASES  # ("approach", "lift")
OBS_MODES = ("thesis", "rich")
# What an episode asks (the lift only): "thesis" is the thesis's reward and success; "precision"
# is the precision lift (`PrecisionLiftTask`): the cube of unknown mass must be brought to the
# goal and HELD there within success_dist to the end of the episode, and every step pays for
# the stiffness used, so the cheapest K that holds depends on the mass.
TASK_KINDS = ("thesis", "precision")
GOAL_MODES = ("thesis", "random")
WORKSPACE_LOW = (0.30, -0.22, 0.02)
WORKSPACE_HIGH = (0.70, 0.22, 0.47)
CUBE_SPAWN_LOW = (0.35, -0.15)
CUBE_SPAWN_HIGH = (0.60, 0.15)
THESIS_LIFT_GOAL_XY = (0.45, 0.11)
LIFT_HEIGHT = 0.22  # m above the grasp point (thesis)
# Approach start poses and random lift goals: the upper part of the workspace.
UPPER_LOW = (0.35, -0.15, 0.20)
UPPER_HIGH = (0.60, 0.15, 0.40)
MAX_JOINT_SPEED = 100.0  # rad/s; beyond it the simulation has diverged
MASS_LIMIT = robot.MAX_CUBE_MASS  # kg; the gripper's friction margin is sized for 4 kg
LAWS = dyn.LAWS  # ("thesis_text", "thesis_code")
SERVOS = robot.SERVOS  # ("plain", "gravcomp")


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
    task: str = "thesis"  # TASK_KINDS

    @property
    def time_observed(self) -> bool:
        """The observation carries the time (rich: the elapsed fraction of the episode). Then
        the time limit is part of the task and ends it as a termination (the value of the
        last step is exact, Pardo et al. 2018); without time it is a truncation that the
        learner bootstraps through."""
        return self.obs == "rich"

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
        return 6 if self.obs == "thesis" else 13

    @property
    def act_dim(self) -> int:
        return 3


def check_config(cfg: EnvConfig) -> None:
    """The rules that tie several fields together (each field's own range and choices are
    declared with it, in `vicjax.config`). ValueError naming the field."""
    for field, value, allowed in (
        ("env.phase", cfg.phase, TASKS),
        ("env.interface", cfg.interface, robot.INTERFACES),
        ("env.obs", cfg.obs, OBS_MODES),
        ("env.goal", cfg.goal, GOAL_MODES),
        ("env.law", cfg.law, LAWS),
        ("env.servo", cfg.servo, SERVOS),
        ("env.task", cfg.task, TASK_KINDS),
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
    if cfg.task == "precision" and cfg.phase != "lift":
        raise ValueError(
            f"env.task = 'precision' is the precision lift and needs env.phase = 'lift', "
            f"got {cfg.phase!r}"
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
    # The precision lift's reward (env.task = "precision"): hold_bonus per step within
    # success_dist, minus stiffness_cost per step per kN/m of the mean translational K
    hold_bonus: float = 10.0
    stiffness_cost: float = 1.0


class StepMetrics(NamedTuple):
    success: jax.Array  # bool: the thesis's success, within success_dist at some step so far
    dist: jax.Array  # (3,) |x_d - p| per axis, m
    dropped: jax.Array  # bool
    diverged: jax.Array  # bool
    mass: jax.Array  # kg, the episode's cube mass
    done: jax.Array  # bool: terminated or truncated at this step
    episode_return: jax.Array  # the episode's return up to and including this step
    episode_length: jax.Array  # its length in steps so far
    # "held": within success_dist now and for the last hold_steps steps (read it at the end)
    held: jax.Array = False
    overshoot: jax.Array = 0.0  # m, farthest the TCP went past the goal along start -> goal
    settle_steps: jax.Array = 0  # steps before the current run within success_dist began


class EnvState(NamedTuple):
    """One environment (or a batch along a leading axis of every leaf)."""

    data: mjx.Data  # MJX data; qpos, qvel, ctrl current (derived stages may be stale)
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


class Frame(NamedTuple):
    """What a rollout records of one environment at one step (for plots and videos)."""

    pos: jax.Array  # (3,) TCP position, m
    dist: jax.Array  # (3,) |x_d - p| per axis, m
    stiffness: jax.Array  # (3,) translational stiffness the action chose, N/m
    qpos: jax.Array  # (nq,) the whole scene's joint positions (to replay and render)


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
        self._check_action(action)
        return jax.vmap(self._step_and_reset, in_axes=(0, 0, None))(state, action, params)

    def transition(self, state, action: jax.Array, params):
        """Batched step_env: no time limit, no reset (evaluation rollouts freeze finished
        environments themselves)."""
        self._check_action(action)
        return jax.vmap(self.step_env, in_axes=(0, 0, None))(state, action, params)

    def _check_action(self, action):
        want = (self.cfg.num_envs, self.cfg.act_dim)
        if action.shape != want:
            raise ValueError(f"action must have shape {want}, got {action.shape}")

    def _step_and_reset(self, state, action, params):
        key, k_reset = jax.random.split(state.key)
        s = self.step_env(state._replace(key=key), action, params)
        timeout = (s.t >= self.cfg.episode_steps) & ~s.terminated
        observed = self.cfg.time_observed
        terminated = s.terminated | (timeout & observed)
        truncated = timeout & (not observed)
        done = terminated | truncated
        fresh = self.reset_env(k_reset, params)
        nxt = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, s)
        return nxt._replace(
            reward=s.reward,
            terminated=terminated,
            truncated=truncated,
            final_obs=s.obs,
            metrics=s.metrics._replace(done=done),
        )


# ---- tasks: what an episode is ---------------------------------------------------------------
class Start(NamedTuple):
    qpos: jax.Array
    q_arm: jax.Array  # (6,) the arm's joint angles in qpos
    goal: jax.Array  # (3,)
    finger_ctrl: jax.Array  # the finger servos' target (0: closed, squeezing)
    grasp_z: jax.Array  # m, the TCP's height at the grasp (EnvState.grasp_z)


@dataclasses.dataclass(frozen=True, eq=False)
class LiftTask:
    """The cube starts grasped on the table; the goal is above it (thesis-fixed or random)."""

    goal_mode: str

    def start(self, env: UR5Env, keys, cube, dtype) -> Start:
        q, qpos = env._grasped(cube)
        # the grasp reached by IK, not the sampled point, is where the cube really sits
        cube = qpos[env.robot.cube_qpos[:3]]
        if self.goal_mode == "thesis":
            goal = jnp.array([*THESIS_LIFT_GOAL_XY, 0.0], dtype).at[2].set(cube[2] + LIFT_HEIGHT)
        else:
            goal = _uniform(keys.goal, UPPER_LOW, UPPER_HIGH, dtype)
        return Start(qpos, q, goal, jnp.zeros((), dtype), cube[2])

    def dropped(self, env: UR5Env, d: mjx.Data, tcp, params: EnvParams):
        off = jnp.linalg.norm(d.qpos[env.robot.cube_qpos[:3]] - tcp)
        return ~(off <= params.drop_dist)

    @staticmethod
    def payload(mass):
        return mass  # the arm carries the cube

    @staticmethod
    def reward(diff, arrived, near, stiffness, params: EnvParams):
        return thesis_reward(diff, arrived, params)


@dataclasses.dataclass(frozen=True, eq=False)
class PrecisionLiftTask(LiftTask):
    """The precision lift: the thesis's lift start and goal, but the episode runs to its time
    limit (env.end_on_success = false, checked by the config) and its reward is
    `precision_reward`: distance, a bonus for every step held within success_dist, and a cost
    on the stiffness used. Its success is the "held" one (StepMetrics.held)."""

    @staticmethod
    def reward(diff, arrived, near, stiffness, params: EnvParams):
        return precision_reward(diff, near, stiffness, params)


@dataclasses.dataclass(frozen=True, eq=False)
class ApproachTask:
    """The open gripper starts above the table; the goal is the cube's grasp point."""

    def start(self, env: UR5Env, keys, cube, dtype) -> Start:
        r = env.robot
        start = _uniform(keys.start, UPPER_LOW, UPPER_HIGH, dtype)
        q_home = jnp.asarray(kinematics.Q_HOME, dtype)
        q = dyn.ik_dls(
            kinematics.tcp_kinematics, q_home, start, env.grasp_rotation(dtype),
            env.cfg.reset_ik_iters,
        )  # fmt: skip
        qpos = jnp.asarray(r.mj_model.qpos0, dtype).at[r.arm_qpos].set(q)
        qpos = qpos.at[r.finger_qpos].set(r.finger_open)
        qpos = qpos.at[r.cube_qpos].set(jnp.concatenate([cube, jnp.array([1.0, 0, 0, 0], dtype)]))
        return Start(qpos, q, cube, jnp.asarray(r.finger_open, dtype), cube[2])

    def dropped(self, env: UR5Env, d: mjx.Data, tcp, params: EnvParams):
        return jnp.zeros((), bool)

    @staticmethod
    def payload(mass):
        return jnp.zeros_like(mass)  # the open gripper carries nothing

    @staticmethod
    def reward(diff, arrived, near, stiffness, params: EnvParams):
        return thesis_reward(diff, arrived, params)


# ---- interfaces: how the law's output reaches the arm -----------------------------------------
def _servo_track(env: UR5Env, m, state: EnvState, q_c, params: EnvParams) -> mjx.Data:
    """The joint servos' part of a control step (both admittance laws): the target moves
    linearly from the measured q to q_c over the move (env.control_dt), then stays at q_c for
    the settle (env.settle_dt); a payload feedforward (EnvParams.payload_comp) offsets it."""
    cfg, r, d = env.cfg, env.robot, state.data
    q0 = d.qpos[r.arm_qpos]
    offset = env.payload_offset(q_c, state.mass, params)

    # Streamed like a real UR5 servo command: the target moves linearly from q to q_c
    # over the move instead of jumping, so a 0.2 m step does not jerk the cube loose.
    def move(i, x):
        frac = (i + 1).astype(q0.dtype) / cfg.substeps
        target = q0 + frac * (q_c - q0) + offset
        return mjx.step(m, x.replace(ctrl=x.ctrl.at[r.arm_act].set(target)))

    d = jax.lax.fori_loop(0, cfg.substeps, move, d)
    if cfg.settle_substeps:  # static: no settle, no loop (the thesis_text default)
        # the last move step left the target at q_c + offset: the servos hold it
        d = jax.lax.fori_loop(0, cfg.settle_substeps, lambda _, x: mjx.step(m, x), d)
    return d


class _ServoInterface:
    """What both admittance laws share: the joint servos hold the start pose, a control step
    turns the law's position command (the subclass's `command`) into the joint target q_c by
    DLS IK in the grasp orientation, and the servos track it (`_servo_track`)."""

    def arm_ctrl(self, q_arm):
        return q_arm  # the servos hold the start pose

    def joint_target(self, env: UR5Env, m, state: EnvState, action, params: EnvParams):
        """q_c, the joint target of the control step."""
        p_c, q = self.command(env, m, state, action, params)
        return dyn.ik_dls(
            kinematics.tcp_kinematics, q, p_c, env.grasp_rotation(q.dtype), env.cfg.ik_iters
        )

    def control(self, env: UR5Env, m, state: EnvState, action, params: EnvParams) -> mjx.Data:
        return _servo_track(env, m, state, self.joint_target(env, m, state, action, params), params)


@dataclasses.dataclass(frozen=True, eq=False)
class AdmittanceInterface(_ServoInterface):
    """The thesis's position-controlled UR5 as its text writes the law (SPEC section 2,
    env.law = "thesis_text"): W -> admittance -> position command -> DLS IK -> joint servos
    tracking the target over the move, then holding it for the settle."""

    def stiffness(self, controller, action, params: EnvParams):
        """The translational K the action chooses, N/m."""
        return dyn.impedance(controller, action, params.law).k[:3]

    def command(self, env: UR5Env, m, state: EnvState, action, params: EnvParams):
        """(p_c, q) the law's position command (m) for the state and the measured joints."""
        cfg, law = env.cfg, params.law
        s, err, xdot = env.law_inputs(m, robot.refresh_arm(m, state.data), state.goal)
        ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
        p_c = dyn.admittance_position(
            params.controller, cfg.phase, action, err, xdot, ts, s.pos, state.mass,
            cfg.control_dt, jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH), law,
        )  # fmt: skip
        return p_c, s.q


@dataclasses.dataclass(frozen=True, eq=False)
class ThesisCodeAdmittance(_ServoInterface):
    """The thesis's position-controlled UR5 as its code ran the law (SPEC 2b, env.law =
    "thesis_code"): `dynamics.thesis_code_command` (positions in cm, K per cm, the 0.01-scaled
    step without 1/2, the lift's K_a sign, the step clip, the code's box with z relative to the
    episode's grasp height) -> DLS IK -> the same servos as `AdmittanceInterface`.

    The code's t is env.control_dt (the move time, static; EnvParams.code.t is not read) and
    its wait before the next reading is env.settle_dt. The controlled point is the TCP, as
    everywhere in vicjax; the code's was the flange, a fixed offset along the tool axis
    (vertical in the grasp orientation), so only the box's z bounds move with it: they are
    taken relative to the grasp height of the same point."""

    def stiffness(self, controller, action, params: EnvParams):
        """The translational K the action chooses, N/m (the code's K is per cm)."""
        return dyn.thesis_code_impedance(controller, action, params.code).k[:3] * dyn.CM_PER_M

    def command(self, env: UR5Env, m, state: EnvState, action, params: EnvParams):
        """(p_c, q) the law's position command (m) for the state and the measured joints."""
        s, err, xdot = env.law_inputs(m, robot.refresh_arm(m, state.data), state.goal)
        ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, params.law.singular_damping)
        code = params.code._replace(t=env.cfg.control_dt)
        p_c = dyn.thesis_code_command(
            params.controller, env.cfg.phase, action, err, xdot, ts, s.pos, state.mass,
            state.grasp_z, code,
        )  # fmt: skip
        return p_c, s.q


@dataclasses.dataclass(frozen=True, eq=False)
class TorqueInterface:
    """tau = J^T W at every physics step, clipped to the torque limits; the cube's weight acts
    through the physics alone (SPEC section 2)."""

    def arm_ctrl(self, q_arm):
        return jnp.zeros_like(q_arm)

    def stiffness(self, controller, action, params: EnvParams):
        """The translational K the action chooses, N/m."""
        return dyn.impedance(controller, action, params.law).k[:3]

    def control(self, env: UR5Env, m, state: EnvState, action, params: EnvParams) -> mjx.Data:
        r, law, d, goal = env.robot, params.law, state.data, state.goal
        limit = jnp.asarray(r.torque_limit, d.qpos.dtype)

        def torque(dd):
            s, err, xdot = env.law_inputs(m, dd, goal)
            ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
            tau = dyn.torque_command(params.controller, action, err, xdot, ts, s.jac, limit, law)
            return dd.ctrl.at[r.arm_act].set(tau)

        return jax.lax.fori_loop(
            0, env.cfg.substeps, lambda _, x: robot.controlled_step(m, x, torque), d
        )


class _Keys(NamedTuple):
    mass: jax.Array
    cube: jax.Array
    start: jax.Array
    goal: jax.Array
    next: jax.Array


def _uniform(key, lo, hi, dtype):
    return jax.random.uniform(
        key, (len(lo),), dtype, minval=jnp.asarray(lo, dtype), maxval=jnp.asarray(hi, dtype)
    )


@dataclasses.dataclass(frozen=True, eq=False)
class UR5Env(Environment):
    """The UR5 approach / lift environment for one static configuration."""

    cfg: EnvConfig
    robot: robot.Robot
    task: LiftTask | PrecisionLiftTask | ApproachTask
    interface: AdmittanceInterface | ThesisCodeAdmittance | TorqueInterface

    @classmethod
    def create(cls, cfg: EnvConfig) -> UR5Env:
        check_config(cfg)
        if cfg.phase == "approach":
            task = ApproachTask()
        elif cfg.task == "precision":
            task = PrecisionLiftTask(cfg.goal)
        else:
            task = LiftTask(cfg.goal)
        if cfg.interface == "torque":
            iface = TorqueInterface()
        elif cfg.law == "thesis_code":
            iface = ThesisCodeAdmittance()
        else:
            iface = AdmittanceInterface()
        rob = robot.load(cfg.interface, timestep=cfg.physics_dt, servo=cfg.servo)
        return cls(cfg=cfg, robot=rob, task=task, interface=iface)

    # ---- the single-environment core ------------------------------------------------------
    def reset_env(self, key: jax.Array, params: EnvParams) -> EnvState:
        r = self.robot
        dtype = r.model.body_mass.dtype
        keys = _Keys(*jax.random.split(key, 5))
        mass = jax.random.uniform(
            keys.mass, (), dtype, minval=params.mass_low, maxval=params.mass_high
        )
        cube_xy = _uniform(keys.cube, CUBE_SPAWN_LOW, CUBE_SPAWN_HIGH, dtype)
        cube = jnp.concatenate([cube_xy, jnp.full((1,), r.cube_half, dtype)])
        st = self.task.start(self, keys, cube, dtype)
        m = self.model(mass)
        ctrl = jnp.zeros((m.nu,), dtype).at[r.finger_act].set(st.finger_ctrl)
        ctrl = ctrl.at[r.arm_act].set(self.interface.arm_ctrl(st.q_arm))
        d = mjx.make_data(m).replace(qpos=st.qpos, ctrl=ctrl)
        zeros3 = jnp.zeros((3,), dtype)
        t0 = jnp.zeros((), jnp.int32)
        obs = self.observe(d, st.goal, zeros3, t0)
        false, zero = jnp.zeros((), bool), jnp.zeros((), dtype)
        to_goal = st.goal - kinematics.tcp_pose(st.q_arm)[0]
        heading = to_goal / jnp.maximum(jnp.linalg.norm(to_goal), 1e-6)
        return EnvState(
            data=d,
            key=keys.next,
            mass=mass,
            goal=st.goal,
            prev_action=zeros3,
            t=t0,
            ret=zero,
            obs=obs,
            reward=zero,
            terminated=false,
            truncated=false,
            final_obs=obs,
            metrics=StepMetrics(
                success=false,
                dist=jnp.abs(st.goal - kinematics.tcp_pose(st.q_arm)[0]),
                dropped=false,
                diverged=false,
                mass=mass,
                done=false,
                episode_return=zero,
                episode_length=t0,
                held=false,
                overshoot=zero,
                settle_steps=t0,
            ),
            reached=false,
            streak=t0,
            overshoot=zero,
            heading=heading,
            grasp_z=st.grasp_z,
        )

    def step_env(self, state: EnvState, action: jax.Array, params: EnvParams) -> EnvState:
        """One control period of one environment: the law, the physics substeps, reward and
        termination. No time limit and no reset (see `Environment.step`)."""
        r = self.robot
        action = jnp.clip(action, -1.0, 1.0)
        m = self.model(state.mass)
        d = self.interface.control(self, m, state, action, params)

        diverged = ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)))
        diverged |= jnp.any(jnp.abs(d.qvel[r.arm_dof]) > MAX_JOINT_SPEED)
        p, _ = self.tcp(d)
        diff = state.goal - p
        dist = jnp.linalg.norm(diff)
        dropped = ~diverged & self.task.dropped(self, d, p, params)
        near = (dist <= params.success_dist) & ~dropped & ~diverged
        arrived = near & ~state.reached  # the first entry: the thesis's bonus, once
        k = self.interface.stiffness(params.controller, action, params)
        reward = jnp.where(diverged, 0.0, self.task.reward(diff, arrived, near, k, params))
        terminated = (arrived & params.end_on_success) | dropped | diverged
        t = state.t + 1
        ret = state.ret + reward
        streak = jnp.where(near, state.streak + 1, 0)
        past = jnp.where(diverged, 0.0, jnp.maximum(jnp.dot(-diff, state.heading), 0.0))
        reached = state.reached | near
        overshoot = jnp.maximum(state.overshoot, past)
        # no NaN leaves the environment: a diverged state is reported, then reset by `step`
        obs = jnp.where(diverged, 0.0, self.observe(d, state.goal, action, t))
        return state._replace(
            data=d,
            prev_action=action,
            t=t,
            ret=ret,
            obs=obs,
            reward=reward,
            terminated=terminated,
            truncated=jnp.zeros((), bool),
            final_obs=obs,
            metrics=StepMetrics(
                success=reached,
                dist=jnp.where(diverged, 0.0, jnp.abs(diff)),
                dropped=dropped,
                diverged=diverged,
                mass=state.mass,
                done=terminated,
                episode_return=ret,
                episode_length=t,
                held=streak >= params.hold_steps,
                overshoot=overshoot,
                settle_steps=t - streak,
            ),
            reached=reached,
            streak=streak,
            overshoot=overshoot,
        )

    # ---- helpers ----------------------------------------------------------------------------
    def model(self, mass) -> mjx.Model:
        return robot.with_cube_mass(self.robot, self.robot.model, mass)

    @staticmethod
    def grasp_rotation(dtype):
        return kinematics.tcp_pose(jnp.asarray(kinematics.Q_HOME, dtype))[1]

    def _grasped(self, point):
        """(q, qpos): the arm by IK from q_home with its TCP at `point` in the grasp
        orientation, the cube centred between the closed fingers there."""
        dtype = self.robot.model.body_mass.dtype
        q_home = jnp.asarray(kinematics.Q_HOME, dtype)
        q = dyn.ik_dls(
            kinematics.tcp_kinematics, q_home, point, self.grasp_rotation(dtype),
            self.cfg.reset_ik_iters,
        )  # fmt: skip
        return q, robot.grasp_qpos(self.robot, q)

    def grasp_at(self, state: EnvState, points) -> EnvState:
        """`state` (a batch) with every environment's cube grasped at rest at `points` (B, 3),
        the fingers squeezing, the grasp height (grasp_z) theirs; goals, masses and counters
        unchanged. For tests, demos and scripted hand-overs (a scripted grasp between an
        approach and a lift policy)."""
        r = self.robot

        def one(d, point, goal, t, prev):
            q, qpos = self._grasped(point)
            ctrl = d.ctrl.at[r.finger_act].set(0.0).at[r.arm_act].set(self.interface.arm_ctrl(q))
            d = d.replace(qpos=qpos, qvel=jnp.zeros_like(d.qvel), ctrl=ctrl)
            return d, self.observe(d, goal, prev, t)

        data, obs = jax.vmap(one)(state.data, points, state.goal, state.t, state.prev_action)
        grasp_z = jnp.asarray(points, state.grasp_z.dtype)[:, 2]
        return state._replace(data=data, obs=obs, final_obs=obs, grasp_z=grasp_z)

    def tcp(self, d: mjx.Data):
        """TCP position and velocity from qpos, qvel through the law's DH kinematics (equal to
        MJX's site by test), so no forward pass is needed to observe."""
        p, _, jac = kinematics.tcp_kinematics(d.qpos[self.robot.arm_qpos])
        return p, jac[:3] @ d.qvel[self.robot.arm_dof]

    @staticmethod
    def obs_position(obs):
        """The TCP position (m) an observation carries: its first three entries unscaled."""
        lo, hi = jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH)
        return lo + (obs[..., :3] + 1.0) * (hi - lo) / 2.0

    def observe(self, d: mjx.Data, goal, prev_action, t):
        """thesis: [p, x_d] scaled over the workspace to [-1, 1]; rich adds pdot (m/s), the
        previous action and the elapsed fraction of the episode."""
        lo, hi = jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH)

        def scale(x):
            return 2.0 * (x - lo) / (hi - lo) - 1.0

        p, pdot = self.tcp(d)
        parts = [scale(p), scale(goal)]
        if self.cfg.obs == "rich":
            frac = t.astype(p.dtype) / self.cfg.episode_steps
            parts += [pdot, prev_action, frac[None]]
        return jnp.concatenate(parts)

    def frames(self, state: EnvState, action, params: EnvParams) -> Frame:
        """A batch's Frame: where each environment is after `action` was applied."""

        def one(s, a):
            k = self.interface.stiffness(params.controller, jnp.clip(a, -1.0, 1.0), params)
            return Frame(self.obs_position(s.obs), s.metrics.dist, k, s.data.qpos)

        return jax.vmap(one)(state, action)

    def payload_offset(self, q_c, mass, params: EnvParams):
        """The servos' payload feedforward as a joint-target offset (rad): kp^-1 J_p^T f with
        f = -c m g_world the force that holds the carried cube at the TCP (its centre sits
        there), c = params.payload_comp, J_p evaluated at the target q_c where the arm rests."""
        r = self.robot
        _, _, jac = kinematics.tcp_kinematics(q_c)
        g = jnp.asarray(r.mj_model.opt.gravity, q_c.dtype)
        hold = -params.payload_comp * self.task.payload(mass) * g
        return jac[:3].T @ hold / jnp.asarray(r.servo_kp, q_c.dtype)

    def law_inputs(self, m, d, goal):
        """(ArmState, x_d - x with the orientation error, xdot = J qdot) from current data."""
        s = robot.arm_state(self.robot, m, d)
        r_grasp = self.grasp_rotation(s.pos.dtype)
        err = jnp.concatenate([goal - s.pos, kinematics.orientation_error(s.rot, r_grasp)])
        return s, err, s.jac @ s.qdot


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
