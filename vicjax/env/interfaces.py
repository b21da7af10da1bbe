"""The interfaces: how the control law's output reaches the arm (SPEC section 2).

Owns the three ways a control step drives the arm, each a small strategy object chosen once
when the environment is created (`make_interface`):

- `AdmittanceInterface` (env.law = "thesis_text", the thesis's equations in SI) and
  `ThesisCodeAdmittance` (env.law = "thesis_code", SPEC 2b): the law runs once per control step
  on the state read at its start; its position command goes through DLS IK to a joint target
  q_c, and the joint position servos track it over the period (a linear ramp from the measured
  q over the move, then held for the settle). The whole period's servo targets are known at its
  start, so they go to the engine as one open-loop sequence.
- `TorqueInterface`: tau = J^T W, re-evaluated at every physics step from that step's state,
  clipped to the torque limits (a closed loop inside the engine).

The law's inputs always come from the law's own model of the arm (`vicjax.arm_model`), never
from the engine, so every engine runs the same law.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from vicjax import dynamics as dyn
from vicjax import kinematics
from vicjax.env import arm
from vicjax.env.arm import Rig
from vicjax.env.types import WORKSPACE_HIGH, WORKSPACE_LOW, EnvConfig, EnvParams, EnvState, Physics


class _ServoInterface:
    """What both admittance laws share: the joint servos hold the start pose, a control step
    turns the law's position command (the subclass's `command`) into the joint target q_c by
    DLS IK in the grasp orientation, and the servos track it over the period."""

    def arm_ctrl(self, q_arm):
        return q_arm  # the servos hold the start pose

    def joint_target(self, env: Rig, state: EnvState, action, params: EnvParams):
        """q_c, the joint target of the control step."""
        p_c, q = self.command(env, state, action, params)
        return dyn.ik_dls(
            kinematics.tcp_kinematics, q, p_c, arm.grasp_rotation(q.dtype), env.cfg.ik_iters
        )

    def servo_targets(self, env: Rig, state: EnvState, q_c, params: EnvParams):
        """The ctrl of every physics step of the period (steps, nu): the arm servos' target
        moves linearly from the measured q to q_c over the move (env.control_dt), streamed like
        a real UR5 servo command so that a 0.2 m step does not jerk the cube loose, then stays
        at q_c for the settle (env.settle_dt); a payload feedforward (EnvParams.payload_comp)
        offsets it; the fingers keep their command."""
        cfg, r, d = env.cfg, env.robot, state.data
        q0 = d.qpos[r.arm_qpos]
        offset = arm.payload_offset(r, q_c, env.task.payload(state.mass), params)
        frac = jnp.arange(1, cfg.substeps + 1, dtype=q0.dtype) / cfg.substeps
        frac = jnp.concatenate([frac, jnp.ones((cfg.settle_substeps,), q0.dtype)])
        targets = q0 + frac[:, None] * (q_c - q0) + offset
        return (
            jnp.broadcast_to(d.ctrl, (frac.shape[0], d.ctrl.shape[0])).at[:, r.arm_act].set(targets)
        )

    def control(self, env: Rig, state: EnvState, action, params: EnvParams) -> Physics:
        q_c = self.joint_target(env, state, action, params)
        return env.engine.run(state.mass, state.data, self.servo_targets(env, state, q_c, params))


@dataclasses.dataclass(frozen=True, eq=False)
class AdmittanceInterface(_ServoInterface):
    """The thesis's position-controlled UR5 as its text writes the law (SPEC section 2,
    env.law = "thesis_text"): W -> admittance -> position command -> DLS IK -> joint servos
    tracking the target over the move, then holding it for the settle."""

    def stiffness(self, controller, action, params: EnvParams):
        """The translational K the action chooses, N/m."""
        return dyn.impedance(controller, action, params.law).k[:3]

    def command(self, env: Rig, state: EnvState, action, params: EnvParams):
        """(p_c, q) the law's position command (m) for the state and the measured joints."""
        cfg, law = env.cfg, params.law
        s, err, xdot = arm.law_inputs(env.robot, state.data, state.goal)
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

    def command(self, env: Rig, state: EnvState, action, params: EnvParams):
        """(p_c, q) the law's position command (m) for the state and the measured joints."""
        s, err, xdot = arm.law_inputs(env.robot, state.data, state.goal)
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

    def torque(self, env: Rig, phys: Physics, goal, action, params: EnvParams):
        """The ctrl of one physics step: the law on that step's own state."""
        r, law = env.robot, params.law
        s, err, xdot = arm.law_inputs(r, phys, goal)
        ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
        limit = jnp.asarray(r.torque_limit, phys.qpos.dtype)
        tau = dyn.torque_command(params.controller, action, err, xdot, ts, s.jac, limit, law)
        return phys.ctrl.at[r.arm_act].set(tau)

    def control(self, env: Rig, state: EnvState, action, params: EnvParams) -> Physics:
        def law(phys):
            return self.torque(env, phys, state.goal, action, params)

        return env.engine.run_closed(state.mass, state.data, env.cfg.substeps, law)


def make_interface(cfg: EnvConfig) -> AdmittanceInterface | ThesisCodeAdmittance | TorqueInterface:
    """The interface `cfg` asks for (its fields already checked by `check_config`)."""
    if cfg.interface == "torque":
        return TorqueInterface()
    if cfg.law == "thesis_code":
        return ThesisCodeAdmittance()
    return AdmittanceInterface()
