"""The UR5 pick environment (SPEC section 3): the single-environment core, gymnax-style.

Owns `UR5Env`: episode sampling (cube mass, cube position, start pose and goal, through the
task), the control step (the interface runs the law and the engine steps the physics), and
what follows it: observations, reward, success / dropped / diverged termination and the
per-step metrics. `reset_env(key, params)` and `step_env(state, action, params)` act on ONE
environment and are pure and jittable; `step_env` is the transition alone (no time limit, no
reset), so a library that owns those (Brax's wrappers) can wrap it. The batched `reset` /
`step` / `transition` come from `vicjax.env.batched.Environment`.

Three strategy objects are chosen once, when the environment is created, and `UR5Env` never
tests their names: the task (`vicjax.env.tasks`: approach, lift, precision lift), the
interface (`vicjax.env.interfaces`: the thesis text's or code's admittance law through the
joint servos, or the torque law) and the physics engine (`vicjax.env.engines`: MJX or C
MuJoCo). The law's inputs come from the law's own model of the arm (`vicjax.arm_model`), and
observations, reward and termination from the law's DH kinematics of qpos, so nothing here
reads an engine's internals: this module is where the world's state becomes the law's inputs.
The law drives the TCP; what is observed, rewarded and judged is the measured point, the TCP
unless `EnvParams.measure_offset` moves it (the thesis lift code's finger link, SPEC 2b).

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
from typing import NamedTuple

import jax
import jax.numpy as jnp

from vicjax import kinematics, robot
from vicjax.env import arm, engines
from vicjax.env.arm import float_dtype
from vicjax.env.batched import Environment
from vicjax.env.interfaces import (
    AdmittanceInterface,
    ThesisCodeAdmittance,
    TorqueInterface,
    make_interface,
)
from vicjax.env.tasks import (
    CUBE_SPAWN_HIGH,
    CUBE_SPAWN_LOW,
    ApproachTask,
    LiftTask,
    PrecisionLiftTask,
    make_task,
    uniform,
)
from vicjax.env.types import (
    ERROR_CLIP,
    ERROR_UNIT,
    MAX_JOINT_SPEED,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    EnvConfig,
    EnvParams,
    EnvState,
    Frame,
    Physics,
    StepMetrics,
    check_config,
)


def measured(p, offset):
    """The point observed, rewarded and judged: the TCP p (..., 3) + offset (m, world;
    EnvParams.measure_offset)."""
    return p + jnp.asarray(offset, p.dtype)


class _Keys(NamedTuple):
    mass: jax.Array
    cube: jax.Array
    start: jax.Array
    goal: jax.Array
    next: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class UR5Env(Environment):
    """The UR5 approach / lift environment for one static configuration."""

    cfg: EnvConfig
    robot: robot.Robot
    task: LiftTask | PrecisionLiftTask | ApproachTask
    interface: AdmittanceInterface | ThesisCodeAdmittance | TorqueInterface
    engine: engines.Engine  # MjxEngine or MujocoEngine (vicjax.env.engines)

    @classmethod
    def create(cls, cfg: EnvConfig) -> UR5Env:
        check_config(cfg)
        # the names first (each ValueError names its field), before the scene is loaded
        task, engine = make_task(cfg), engines.engine_class(cfg.engine)
        rob = robot.load(
            cfg.interface, timestep=cfg.physics_dt, servo=cfg.servo, additions=task.additions
        )
        return cls(
            cfg=cfg, robot=rob, task=task, interface=make_interface(cfg), engine=engine.create(rob)
        )

    def default_params(self) -> EnvParams:
        """EnvParams' defaults, the task's own settings at the task's (`TaskHooks.settings`)."""
        return EnvParams(task=self.task.own_params())

    def run_on(self, params: EnvParams):
        """The thesis's episode ends at its first arrival (env.end_on_success); an evaluation
        runs it on to the time limit so that its held success can say whether it stayed."""
        off = jnp.zeros_like(jnp.asarray(params.end_on_success, bool))
        return params._replace(end_on_success=off), params.end_on_success

    # ---- the single-environment core ------------------------------------------------------
    def reset_env(self, key: jax.Array, params: EnvParams) -> EnvState:
        r = self.robot
        dtype = float_dtype()
        keys = _Keys(*jax.random.split(key, 5))
        mass = jax.random.uniform(
            keys.mass, (), dtype, minval=params.mass_low, maxval=params.mass_high
        )
        cube_xy = uniform(keys.cube, CUBE_SPAWN_LOW, CUBE_SPAWN_HIGH, dtype)
        cube = jnp.concatenate([cube_xy, jnp.full((1,), r.cube_half, dtype)])
        st = self.task.start(self, keys, cube, dtype)
        ctrl = jnp.zeros((r.mj_model.nu,), dtype).at[r.finger_act].set(st.finger_ctrl)
        ctrl = ctrl.at[r.arm_act].set(self.interface.arm_ctrl(st.q_arm))
        nsens = r.mj_model.nsensordata
        sensed = jnp.zeros((nsens,), dtype) if nsens else None  # the steps' structure
        d = Physics(st.qpos, jnp.zeros((r.mj_model.nv,), dtype), ctrl, sensed)
        zeros3 = jnp.zeros((3,), dtype)
        t0 = jnp.zeros((), jnp.int32)
        offset = params.measure_offset
        obs = self.observe(d, self.task.setpoint(st.goal, t0, params), zeros3, t0, offset)
        false, zero = jnp.zeros((), bool), jnp.zeros((), dtype)
        to_goal = st.goal - measured(kinematics.tcp_pose(st.q_arm)[0], offset)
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
                dist=jnp.abs(to_goal),
                dropped=false,
                diverged=false,
                mass=mass,
                done=false,
                episode_return=zero,
                episode_length=t0,
                held=false,
                overshoot=zero,
                settle_steps=t0,
                peak_force=zero,
            ),
            reached=false,
            streak=t0,
            overshoot=zero,
            heading=heading,
            grasp_z=st.grasp_z,
            peak_force=zero,
        )

    def step_env(self, state: EnvState, action: jax.Array, params: EnvParams) -> EnvState:
        """One control period of one environment: the law, the physics substeps, reward and
        termination. No time limit and no reset (see `Environment.step`)."""
        r, task = self.robot, self.task
        action = jnp.clip(action, -1.0, 1.0)
        # the task says where the law aims at this step (x_d) and what the fingers do
        x_d = task.setpoint(state.goal, state.t, params)
        now = state._replace(goal=x_d, data=task.fingers(self, state.data, state.t))
        d = self.interface.control(self, now, action, params)

        diverged = ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)))
        diverged |= jnp.any(jnp.abs(d.qvel[r.arm_dof]) > MAX_JOINT_SPEED)
        p, _ = self.tcp(d)
        diff = x_d - measured(p, params.measure_offset)
        dropped = ~diverged & task.dropped(self, d, p, state.t, params)
        force = jnp.where(diverged, 0.0, task.contact(self, d, state.mass))
        peak_force = jnp.maximum(state.peak_force, force)
        within = task.within(self, d, state.goal, diff, state.t, peak_force, params)
        near = within & ~dropped & ~diverged
        arrived = near & ~state.reached  # the first entry: the thesis's bonus, once
        k = self.interface.stiffness(params.controller, action, params)
        reward = jnp.where(diverged, 0.0, task.reward(diff, arrived, near, k, force, params))
        terminated = (arrived & params.end_on_success) | dropped | diverged
        t = state.t + 1
        ret = state.ret + reward
        streak = jnp.where(near, state.streak + 1, 0)
        past = jnp.where(diverged, 0.0, jnp.maximum(jnp.dot(-diff, state.heading), 0.0))
        reached = state.reached | near
        overshoot = jnp.maximum(state.overshoot, past)
        # no NaN leaves the environment: a diverged state is reported, then reset by `step`
        x_next = task.setpoint(state.goal, t, params)  # what the next step's law aims at
        seen = self.observe(d, x_next, action, t, params.measure_offset)
        obs = jnp.where(diverged, 0.0, seen)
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
                peak_force=peak_force,
            ),
            reached=reached,
            streak=streak,
            overshoot=overshoot,
            peak_force=peak_force,
        )

    # ---- helpers (the arm's own facts live in vicjax.env.arm) ------------------------------
    @staticmethod
    def grasp_rotation(dtype):
        return arm.grasp_rotation(dtype)

    def _grasped(self, point):
        """(q, qpos): the arm grasping the cube at `point` (`arm.grasped`)."""
        return arm.grasped(self.robot, point, self.cfg.reset_ik_iters)

    def grasp_at(self, state: EnvState, points, params: EnvParams | None = None) -> EnvState:
        """`state` (a batch) with every environment's cube grasped at rest at `points` (B, 3),
        the fingers squeezing, the grasp height (grasp_z) theirs; goals, masses and counters
        unchanged. For tests, demos and scripted hand-overs (a scripted grasp between an
        approach and a lift policy). `params` (default EnvParams') says the measured point."""
        r = self.robot
        offset = (params or self.default_params()).measure_offset

        def one(d, point, goal, t, prev):
            q, qpos = self._grasped(point)
            ctrl = d.ctrl.at[r.finger_act].set(0.0).at[r.arm_act].set(self.interface.arm_ctrl(q))
            d = d._replace(qpos=qpos, qvel=jnp.zeros_like(d.qvel), ctrl=ctrl)
            return d, self.observe(d, goal, prev, t, offset)

        data, obs = jax.vmap(one)(state.data, points, state.goal, state.t, state.prev_action)
        grasp_z = jnp.asarray(points, state.grasp_z.dtype)[:, 2]
        return state._replace(data=data, obs=obs, final_obs=obs, grasp_z=grasp_z)

    def tcp(self, d: Physics):
        """TCP position and velocity (`arm.tcp`)."""
        return arm.tcp(self.robot, d)

    @staticmethod
    def obs_position(obs):
        """The measured point (m; the TCP + EnvParams.measure_offset) an observation carries:
        its first three entries unscaled."""
        lo, hi = jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH)
        return lo + (obs[..., :3] + 1.0) * (hi - lo) / 2.0

    @staticmethod
    def obs_fraction(obs, obs_mode: str):
        """The elapsed fraction of the episode an observation carries ("rich" and
        "rich_error": after p, x_d, pdot and the previous action); "thesis" carries none."""
        if obs_mode == "thesis":
            raise ValueError("env.obs = 'thesis' carries no time (a schedule needs rich*)")
        return obs[..., 12]

    def observe(self, d: Physics, goal, prev_action, t, offset=(0.0, 0.0, 0.0)):
        """thesis: [p, x_d] scaled over the workspace to [-1, 1]; rich adds pdot (m/s), the
        previous action and the elapsed fraction of the episode; rich_error adds the goal
        error in centimetres (see OBS_MODES). p is the measured point: the TCP + `offset`
        (EnvParams.measure_offset)."""
        lo, hi = jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH)

        def scale(x):
            return 2.0 * (x - lo) / (hi - lo) - 1.0

        p, pdot = self.tcp(d)
        p = measured(p, offset)
        parts = [scale(p), scale(goal)]
        if self.cfg.obs != "thesis":
            frac = t.astype(p.dtype) / self.cfg.episode_steps
            parts += [pdot, prev_action, frac[None]]
        if self.cfg.obs == "rich_error":
            err = (goal - p) / ERROR_UNIT
            parts.append(jnp.clip(err, -ERROR_CLIP, ERROR_CLIP))
        return jnp.concatenate(parts)

    def frames(self, state: EnvState, action, params: EnvParams) -> Frame:
        """A batch's Frame: where each environment is after `action` was applied."""

        def one(s, a):
            k = self.interface.stiffness(params.controller, jnp.clip(a, -1.0, 1.0), params)
            return Frame(self.obs_position(s.obs), s.metrics.dist, k, s.data.qpos)

        return jax.vmap(one)(state, action)

    def payload_offset(self, q_c, mass, params: EnvParams):
        """The servos' feedforward for what the task carries at cube mass `mass`
        (`arm.payload_offset`)."""
        return arm.payload_offset(self.robot, q_c, self.task.payload(mass), params)

    def law_inputs(self, d: Physics, goal):
        """The law's inputs at the world's current joints (`arm.law_inputs`)."""
        return arm.law_inputs(self.robot, d, goal)
