"""Batched, functional UR5 approach and lift environments on MJX (SPEC section 3).

Owns: episode sampling (cube mass, cube position, start pose, goal), the per-control-step
pipeline that turns MJX state into the control law's inputs and the law's output into actuator
commands (inside the physics substep scan where the interface needs it), observations, the
thesis reward with its bonuses, success / dropped / diverged termination kept apart from the
time-limit truncation, per-step metrics, and automatic reset of finished environments.

`reset(key, params) -> EnvState` and `step(state, action, params) -> EnvState` work on a whole
batch; both jit, and the batch is a leading axis of every array. `EnvConfig` is static (shapes,
counts, names); `EnvParams` holds floats that may be traced, so a sweep can vmap over them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from vicjax import dynamics as dyn
from vicjax import kinematics, robot
from vicjax._mjx import mjx

OBS_MODES = ("thesis", "rich")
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
THESIS_CONTROL_DT = {"lift": 0.2, "approach": 0.5}
THESIS_SUCCESS_DIST = {"approach": 0.025, "lift": 0.035}
THESIS_AXIS_TOL = {"approach": 0.005, "lift": 0.01}
MAX_JOINT_SPEED = 100.0  # rad/s; beyond it the simulation has diverged


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Static environment settings: changing one recompiles."""

    phase: str = "lift"
    controller: str = "vic"
    interface: str = "admittance"
    obs: str = "thesis"
    goal: str = "thesis"
    num_envs: int = 16
    control_dt: float | None = None  # s; None: the thesis's 0.2 (lift) or 0.5 (approach)
    physics_dt: float = 0.002  # s
    episode_steps: int = 50
    ik_iters: int = 8  # DLS iterations per control step (admittance interface)
    reset_ik_iters: int = 30  # from q_home to an episode's start pose

    def __post_init__(self):
        _one_of("env.phase", self.phase, dyn.PHASES)
        _one_of("env.controller", self.controller, dyn.CONTROLLERS)
        _one_of("env.interface", self.interface, robot.INTERFACES)
        _one_of("env.obs", self.obs, OBS_MODES)
        _one_of("env.goal", self.goal, GOAL_MODES)
        for name in ("num_envs", "episode_steps", "ik_iters", "reset_ik_iters"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"env.{name} must be an integer >= 1, got {v!r}")
        if not (isinstance(self.physics_dt, float | int) and 1e-4 <= self.physics_dt <= 0.02):
            raise ValueError(
                f"env.physics_dt must lie in [0.0001, 0.02] s, got {self.physics_dt!r}"
            )
        dt = self.period
        if not 0 < dt <= 2.0:
            raise ValueError(f"env.control_dt must lie in (0, 2] s, got {dt!r}")
        ratio = dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
            raise ValueError(
                f"env.control_dt ({dt} s) must be a whole number of physics steps of "
                f"env.physics_dt ({self.physics_dt} s); {ratio:.6g} is not an integer"
            )

    @property
    def period(self) -> float:
        """The control period in seconds (the thesis's when control_dt is unset)."""
        return THESIS_CONTROL_DT[self.phase] if self.control_dt is None else self.control_dt

    @property
    def substeps(self) -> int:
        return int(round(self.period / self.physics_dt))

    @property
    def obs_dim(self) -> int:
        return 6 if self.obs == "thesis" else 13

    @property
    def act_dim(self) -> int:
        return 3


class EnvParams(NamedTuple):
    """Floats of the environment; every leaf may be traced (vmapped in a sweep)."""

    law: dyn.LawParams = dyn.LawParams()
    mass_low: float = 1.0  # kg
    mass_high: float = 4.0  # kg
    success_dist: float = 0.035  # m; thesis: 0.025 approach, 0.035 lift
    axis_tol: float = 0.01  # m; thesis: 0.005 approach, 0.01 lift
    dist_scale: float = 100.0  # reward per metre of distance, every step
    success_bonus: float = 2000.0
    axis_bonus: float = 200.0
    drop_dist: float = 0.03  # m; cube centre farther than this from the TCP: dropped
    # None: EnvConfig.controller, fixed at compile time. An int32 index into
    # dynamics.CONTROLLERS: the controller is traced, so one program serves vic, fixed and pd
    # (a sweep vmaps over it).
    controller: jax.Array | None = None


def default_params(cfg: EnvConfig, **overrides) -> EnvParams:
    """The thesis's parameters for cfg's phase (success radius, axis tolerance)."""
    p = EnvParams(success_dist=THESIS_SUCCESS_DIST[cfg.phase], axis_tol=THESIS_AXIS_TOL[cfg.phase])
    return p._replace(**overrides)


def check_params(params: EnvParams) -> None:
    """Host-side validation of concrete parameters (skipped for traced leaves)."""
    try:
        lo, hi = float(params.mass_low), float(params.mass_high)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return
    if not (0.0 < lo <= hi <= robot.MAX_CUBE_MASS) or not math.isfinite(lo + hi):
        raise ValueError(
            f"env.mass_range must satisfy 0 < low <= high <= {robot.MAX_CUBE_MASS:g} kg, "
            f"got [{lo:g}, {hi:g}]"
        )


class StepMetrics(NamedTuple):
    success: jax.Array  # (B,) bool
    dist: jax.Array  # (B, 3) |x_d - p| per axis, m
    dropped: jax.Array  # (B,) bool
    diverged: jax.Array  # (B,) bool
    mass: jax.Array  # (B,) kg, the episode's cube mass
    done: jax.Array  # (B,) bool: terminated or truncated at this step
    episode_return: jax.Array  # (B,) the finished episode's return (valid where done)
    episode_length: jax.Array  # (B,) its length in steps (valid where done)


class EnvState(NamedTuple):
    data: mjx.Data  # batched MJX data; qpos, qvel, ctrl current (derived stages may be stale)
    key: jax.Array  # (B, 2) per-environment PRNG keys
    mass: jax.Array  # (B,) cube mass (never observed)
    goal: jax.Array  # (B, 3)
    prev_action: jax.Array  # (B, 3)
    t: jax.Array  # (B,) int32 steps taken in the current episode
    ret: jax.Array  # (B,) return so far of the current episode
    obs: jax.Array  # (B, obs_dim) observation of the current state (after any reset)
    reward: jax.Array  # (B,) reward of the last step
    terminated: jax.Array  # (B,) bool: success, dropped or diverged (no bootstrap)
    truncated: jax.Array  # (B,) bool: time limit (bootstrap through it)
    final_obs: jax.Array  # (B, obs_dim) observation the last step reached, before a reset
    metrics: StepMetrics


@dataclasses.dataclass(frozen=True, eq=False)
class LiftEnv:
    """The environment for one static configuration. Its methods are pure functions."""

    cfg: EnvConfig
    robot: robot.Robot

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def create(cls, cfg: EnvConfig) -> LiftEnv:
        return cls(cfg=cfg, robot=robot.load(cfg.interface, timestep=cfg.physics_dt))

    # ---- public batched API -------------------------------------------------------------
    def reset(self, key: jax.Array, params: EnvParams) -> EnvState:
        keys = jax.random.split(key, self.cfg.num_envs)
        return jax.vmap(self._reset_one, in_axes=(0, None))(keys, params)

    def step(self, state: EnvState, action: jax.Array, params: EnvParams) -> EnvState:
        if action.shape != (self.cfg.num_envs, self.cfg.act_dim):
            raise ValueError(
                f"action must have shape ({self.cfg.num_envs}, {self.cfg.act_dim}), "
                f"got {action.shape}"
            )
        return jax.vmap(self._step_one, in_axes=(0, 0, None))(state, action, params)

    # ---- one environment ----------------------------------------------------------------
    def _model(self, mass) -> mjx.Model:
        return robot.with_cube_mass(self.robot, self.robot.model, mass)

    def _grasp_rotation(self, dtype):
        return kinematics.tcp_pose(jnp.asarray(kinematics.Q_HOME, dtype))[1]

    def _reset_one(self, key, params: EnvParams) -> EnvState:
        cfg, r = self.cfg, self.robot
        dtype = r.model.body_mass.dtype
        k_mass, k_cube, k_start, k_goal, k_next = jax.random.split(key, 5)
        mass = jax.random.uniform(
            k_mass, (), dtype, minval=params.mass_low, maxval=params.mass_high
        )
        cube_xy = jax.random.uniform(
            k_cube,
            (2,),
            dtype,
            minval=jnp.asarray(CUBE_SPAWN_LOW),
            maxval=jnp.asarray(CUBE_SPAWN_HIGH),
        )
        cube = jnp.concatenate([cube_xy, jnp.full((1,), r.cube_half, dtype)])
        upper_lo, upper_hi = jnp.asarray(UPPER_LOW, dtype), jnp.asarray(UPPER_HIGH, dtype)
        q_home = jnp.asarray(kinematics.Q_HOME, dtype)
        r_grasp = self._grasp_rotation(dtype)
        m = self._model(mass)
        qpos0 = jnp.asarray(r.mj_model.qpos0, dtype)
        ctrl = jnp.zeros((m.nu,), dtype)
        if cfg.phase == "lift":
            q, qpos = self._grasped(cube)
            # the grasp reached by IK, not the sampled point, is where the cube really sits
            cube = qpos[r.cube_qpos[:3]]
            if cfg.goal == "thesis":
                goal = jnp.array([*THESIS_LIFT_GOAL_XY, 0.0], dtype) + jnp.array(
                    [0.0, 0.0, 1.0], dtype
                ) * (cube[2] + LIFT_HEIGHT)
            else:
                goal = jax.random.uniform(k_goal, (3,), dtype, minval=upper_lo, maxval=upper_hi)
            ctrl = ctrl.at[r.finger_act].set(0.0)  # closed: the servos squeeze at their limit
        else:
            start = jax.random.uniform(k_start, (3,), dtype, minval=upper_lo, maxval=upper_hi)
            q = dyn.ik_dls(kinematics.tcp_kinematics, q_home, start, r_grasp, cfg.reset_ik_iters)
            qpos = qpos0.at[r.arm_qpos].set(q).at[r.finger_qpos].set(r.finger_open)
            qpos = qpos.at[r.cube_qpos].set(
                jnp.concatenate([cube, jnp.array([1.0, 0.0, 0.0, 0.0], dtype)])
            )
            goal = cube
            ctrl = ctrl.at[r.finger_act].set(r.finger_open)
        if cfg.interface == "admittance":
            ctrl = ctrl.at[r.arm_act].set(q)
        d = mjx.make_data(m).replace(qpos=qpos, ctrl=ctrl)
        zeros3 = jnp.zeros((3,), dtype)
        obs = self._observe(d, goal, zeros3, jnp.zeros((), jnp.int32))
        false = jnp.zeros((), bool)
        zero = jnp.zeros((), dtype)
        return EnvState(
            data=d,
            key=k_next,
            mass=mass,
            goal=goal,
            prev_action=zeros3,
            t=jnp.zeros((), jnp.int32),
            ret=zero,
            obs=obs,
            reward=zero,
            terminated=false,
            truncated=false,
            final_obs=obs,
            metrics=StepMetrics(
                success=false,
                dist=jnp.abs(goal - kinematics.tcp_pose(q)[0]),
                dropped=false,
                diverged=false,
                mass=mass,
                done=false,
                episode_return=zero,
                episode_length=jnp.zeros((), jnp.int32),
            ),
        )

    def _grasped(self, point):
        """(q, qpos): the arm by IK from q_home with its TCP at `point` in the grasp
        orientation, the cube centred between the closed fingers there."""
        dtype = self.robot.model.body_mass.dtype
        q_home = jnp.asarray(kinematics.Q_HOME, dtype)
        q = dyn.ik_dls(
            kinematics.tcp_kinematics,
            q_home,
            point,
            self._grasp_rotation(dtype),
            self.cfg.reset_ik_iters,
        )
        return q, robot.grasp_qpos(self.robot, q)

    def grasp_at(self, state: EnvState, points) -> EnvState:
        """`state` with every environment's cube grasped at rest at `points` (B, 3), the fingers
        squeezing; goals, masses and counters unchanged. For tests, demos and scripted
        hand-overs (a scripted grasp between an approach and a lift policy)."""
        r = self.robot

        def one(d, point, goal, t, prev):
            q, qpos = self._grasped(point)
            ctrl = d.ctrl.at[r.finger_act].set(0.0)
            if self.cfg.interface == "admittance":
                ctrl = ctrl.at[r.arm_act].set(q)
            d = d.replace(qpos=qpos, qvel=jnp.zeros_like(d.qvel), ctrl=ctrl)
            return d, self._observe(d, goal, prev, t)

        data, obs = jax.vmap(one)(state.data, points, state.goal, state.t, state.prev_action)
        return state._replace(data=data, obs=obs, final_obs=obs)

    def _tcp(self, d: mjx.Data):
        """TCP position and velocity from qpos, qvel through the law's DH kinematics (equal to
        MJX's site by test), so no forward pass is needed to observe."""
        p, _, jac = kinematics.tcp_kinematics(d.qpos[self.robot.arm_qpos])
        return p, jac[:3] @ d.qvel[self.robot.arm_dof]

    @staticmethod
    def obs_position(obs):
        """The TCP position (m) an observation carries: its first three entries unscaled."""
        lo, hi = jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH)
        return lo + (obs[..., :3] + 1.0) * (hi - lo) / 2.0

    def _observe(self, d: mjx.Data, goal, prev_action, t):
        """thesis: [p, x_d] scaled over the workspace to [-1, 1]; rich adds pdot (m/s), the
        previous action and the elapsed fraction of the episode."""
        lo, hi = jnp.asarray(WORKSPACE_LOW), jnp.asarray(WORKSPACE_HIGH)

        def scale(x):
            return 2.0 * (x - lo) / (hi - lo) - 1.0

        p, pdot = self._tcp(d)
        parts = [scale(p), scale(goal)]
        if self.cfg.obs == "rich":
            frac = t.astype(p.dtype) / self.cfg.episode_steps
            parts += [pdot, prev_action, frac[None]]
        return jnp.concatenate(parts)

    def _law_inputs(self, m, d, goal):
        s = robot.arm_state(self.robot, m, d)
        r_grasp = self._grasp_rotation(s.pos.dtype)
        err = jnp.concatenate([goal - s.pos, kinematics.orientation_error(s.rot, r_grasp)])
        xdot = s.jac @ s.qdot
        return s, err, xdot

    def _control(self, m, d, goal, mass, action, params: EnvParams) -> mjx.Data:
        """One control period: the law, then cfg.substeps physics steps."""
        cfg, r = self.cfg, self.robot
        law = params.law
        controller = cfg.controller if params.controller is None else params.controller
        if cfg.interface == "admittance":
            s, err, xdot = self._law_inputs(m, robot.refresh_arm(m, d), goal)
            ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
            p_c = dyn.admittance_position(
                controller,
                cfg.phase,
                action,
                err,
                xdot,
                ts,
                s.pos,
                mass,
                cfg.period,
                jnp.asarray(WORKSPACE_LOW),
                jnp.asarray(WORKSPACE_HIGH),
                law,
            )
            q_c = dyn.ik_dls(
                kinematics.tcp_kinematics, s.q, p_c, self._grasp_rotation(s.q.dtype), cfg.ik_iters
            )
            # Streamed like a real UR5 servo command: the target moves linearly from q to q_c
            # over the period instead of jumping, so a 0.2 m step does not jerk the cube loose.
            q0 = d.qpos[r.arm_qpos]

            def sub(i, x):
                frac = (i + 1).astype(q0.dtype) / cfg.substeps
                return mjx.step(m, x.replace(ctrl=x.ctrl.at[r.arm_act].set(q0 + frac * (q_c - q0))))

            return jax.lax.fori_loop(0, cfg.substeps, sub, d)

        limit = jnp.asarray(r.torque_limit, d.qpos.dtype)

        def torque(dd):
            s, err, xdot = self._law_inputs(m, dd, goal)
            ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
            tau = dyn.torque_command(controller, action, err, xdot, ts, s.jac, limit, law)
            return dd.ctrl.at[r.arm_act].set(tau)

        return jax.lax.fori_loop(
            0, cfg.substeps, lambda _, x: robot.controlled_step(m, x, torque), d
        )

    def _step_one(self, state: EnvState, action, params: EnvParams) -> EnvState:
        cfg, r = self.cfg, self.robot
        key, k_reset = jax.random.split(state.key)
        action = jnp.clip(action, -1.0, 1.0)
        m = self._model(state.mass)
        d = self._control(m, state.data, state.goal, state.mass, action, params)

        diverged = ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)))
        diverged |= jnp.any(jnp.abs(d.qvel[r.arm_dof]) > MAX_JOINT_SPEED)
        p, _ = self._tcp(d)
        diff = state.goal - p
        dist = jnp.linalg.norm(diff)
        if cfg.phase == "lift":
            off = jnp.linalg.norm(d.qpos[r.cube_qpos[:3]] - p)
            dropped = ~diverged & ~(off <= params.drop_dist)
        else:
            dropped = jnp.zeros((), bool)
        success = (dist <= params.success_dist) & ~dropped & ~diverged
        reward = jnp.where(diverged, 0.0, thesis_reward(diff, success, params))
        terminated = success | dropped | diverged
        t = state.t + 1
        truncated = (t >= cfg.episode_steps) & ~terminated
        done = terminated | truncated
        ret = state.ret + reward
        obs = self._observe(d, state.goal, action, t)
        obs = jnp.where(diverged, jnp.zeros_like(obs), obs)
        dist_axes = jnp.where(diverged, jnp.zeros(3, p.dtype), jnp.abs(diff))

        stepped = state._replace(data=d, key=key, prev_action=action, t=t, ret=ret, obs=obs)
        fresh = self._reset_one(k_reset, params)
        nxt = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, stepped)
        return nxt._replace(
            reward=reward,
            terminated=terminated,
            truncated=truncated,
            final_obs=obs,
            metrics=StepMetrics(
                success=success,
                dist=dist_axes,
                dropped=dropped,
                diverged=diverged,
                mass=state.mass,
                done=done,
                episode_return=ret,
                episode_length=t,
            ),
        )


def thesis_reward(diff, success, params: EnvParams):
    """Thesis section 3.3 / 4.2: -100 |x_d - p| every step; on success +2000, and +200 for
    each of x and y within the axis tolerance. diff = x_d - p (3,)."""
    bonus = (
        params.success_bonus
        + params.axis_bonus * (jnp.abs(diff[0]) < params.axis_tol)
        + params.axis_bonus * (jnp.abs(diff[1]) < params.axis_tol)
    )
    return -params.dist_scale * jnp.linalg.norm(diff) + jnp.where(success, bonus, 0.0)


def _one_of(field: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{field} must be one of {list(allowed)}, got {value!r}")
