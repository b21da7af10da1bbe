"""What the tasks, the interfaces and the environment need of the arm, in one module all three
import (so none of them imports another to reach it).

Owns the arm's facts that an episode's start, a control law and an observation share: the grasp
orientation, the arm grasping the cube at a point (DLS IK from q_home, SPEC section 3), the TCP's
position and velocity through the law's DH kinematics, the law's inputs from the law's own
model of the arm (`vicjax.arm_model`, SPEC section 2), and the servos' payload feedforward.
`Rig` names what a task or an interface may read of the environment that holds them (its static
configuration, its scene, its engine and its task), so they are typed without importing
`vicjax.env.ur5`.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax.numpy as jnp

from vicjax import arm_model, kinematics, robot
from vicjax import dynamics as dyn
from vicjax.env.types import EnvConfig, EnvParams, Physics


class Rig(Protocol):
    """The parts of an environment a task or an interface reads (`UR5Env` has them)."""

    cfg: EnvConfig
    robot: robot.Robot
    engine: Any  # an engine of vicjax.env.engines
    task: Any  # a task of vicjax.env.tasks (its payload)


def grasp_rotation(dtype):
    """The TCP's orientation in the grasp (fingers parallel to the cube's faces): q_home's."""
    return kinematics.tcp_pose(jnp.asarray(kinematics.Q_HOME, dtype))[1]


def float_dtype():
    """The float dtype of the environment's arrays: float32, or float64 under jax_enable_x64."""
    return jnp.zeros(()).dtype


def grasped(rob: robot.Robot, point, ik_iters: int):
    """(q, qpos): the arm by IK from q_home with its TCP at `point` in the grasp orientation,
    the cube centred between the closed fingers there."""
    dtype = float_dtype()
    q_home = jnp.asarray(kinematics.Q_HOME, dtype)
    q = dyn.ik_dls(kinematics.tcp_kinematics, q_home, point, grasp_rotation(dtype), ik_iters)
    return q, robot.grasp_qpos(rob, q)


def tcp(rob: robot.Robot, d: Physics):
    """TCP position and velocity from qpos, qvel through the law's DH kinematics (equal to
    MJX's site by test), so no forward pass is needed to observe."""
    p, _, jac = kinematics.tcp_kinematics(d.qpos[rob.arm_qpos])
    return p, jac[:3] @ d.qvel[rob.arm_dof]


def law_inputs(rob: robot.Robot, d: Physics, goal):
    """(ArmState, x_d - x with the orientation error, xdot = J qdot) of the law's model of the
    arm (`vicjax.arm_model`) at the world's current joints: the same inputs whatever engine
    steps the world."""
    s = arm_model.arm_state(d.qpos[rob.arm_qpos], d.qvel[rob.arm_dof])
    err = jnp.concatenate(
        [goal - s.pos, kinematics.orientation_error(s.rot, grasp_rotation(s.pos.dtype))]
    )
    return s, err, s.jac @ s.qdot


def payload_offset(rob: robot.Robot, q_c, carried_mass, params: EnvParams):
    """The servos' payload feedforward as a joint-target offset (rad): kp^-1 J_p^T f with
    f = -c m g_world the force that holds the carried mass at the TCP (the cube's centre sits
    there), c = params.payload_comp, J_p evaluated at the target q_c where the arm rests."""
    _, _, jac = kinematics.tcp_kinematics(q_c)
    g = jnp.asarray(rob.mj_model.opt.gravity, q_c.dtype)
    hold = -params.payload_comp * carried_mass * g
    return jac[:3].T @ hold / jnp.asarray(rob.servo_kp, q_c.dtype)
