"""The variable impedance / admittance control law of SPEC section 2, as pure array functions.

Owns: the task-space terms (Lambda, mu xdot, gamma; thesis Eq. 2.11), the action-to-stiffness map
and D = xi K (Eq. 3.4), the three controllers `vic`, `fixed`, `pd` (Eq. 2.13), the admittance
acceleration with the lift-phase weight term (Eq. 3.1, 3.2), acceleration to a clipped position
command (Eq. 3.3), damped-least-squares IK that holds the grasp orientation, and the torque
interface tau = J^T W with torque limits.

Every function works on unbatched arrays (one arm) and is jittable and vmappable; `phase` is a
static string; `controller` is either a static name or a traced integer index into CONTROLLERS
(so a sweep can vmap vic, fixed and pd through one compiled program). Nothing here imports
MuJoCo: `vicjax.env` turns simulator state into these inputs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from vicjax.kinematics import orientation_error

CONTROLLERS = ("vic", "fixed", "pd")
PHASES = ("approach", "lift")
GRAVITY = 9.81


class LawParams(NamedTuple):
    """Floats of the law; all may be traced (a sweep vmaps over them). Thesis values default."""

    k_low: float = -1200.0  # N/m, stiffness at action -1 (thesis lift: -1200)
    k_high: float = 1200.0  # N/m, stiffness at action +1
    k_fixed: float = 480.0  # N/m, the `fixed` controller's translational stiffness
    k_rot: float = 50.0  # N m/rad, rotational stiffness (not learned)
    xi: float = 10.0  # D = xi K (Eq. 3.4), also D_ad = xi K_ad
    m_d: float = 3.0  # admittance inertia M_d = m_d I
    k_ad: float = 1.0  # admittance stiffness K_ad = k_ad I
    d_max: float = 0.2  # m, largest position-command step per control period
    singular_damping: float = 1e-3  # lambda of the damped inverse J^T (J J^T + lambda^2 I)^-1


class TaskSpace(NamedTuple):
    jinv_t: jax.Array  # (6, 6) damped J^-T
    lam: jax.Array  # (6, 6) Lambda = J^-T M J^-1
    mu_xdot: jax.Array  # (6,) mu xdot = J^-T (b - g) - Lambda Jdot qdot
    gamma: jax.Array  # (6,) gamma = J^-T g


class Impedance(NamedTuple):
    k: jax.Array  # (6,) diagonal of K(t)
    d: jax.Array  # (6,) diagonal of D(t) = xi K(t)


def damped_inverse_transpose(jac, damping):
    """J^-T as (J J^T + lambda^2 I)^-1 J: exact for a regular J when lambda -> 0, bounded near
    singularities (the transpose of the damped pseudo-inverse J^T (J J^T + lambda^2 I)^-1)."""
    n = jac.shape[0]
    return jnp.linalg.solve(jac @ jac.T + damping**2 * jnp.eye(n, dtype=jac.dtype), jac)


def task_space(jac, mass, bias, grav, jdot_qdot, damping=1e-3) -> TaskSpace:
    """Task-space dynamics terms of thesis Eq. 2.11 from joint-space M, b = C qdot + g and g."""
    jit = damped_inverse_transpose(jac, damping)
    lam = jit @ mass @ jit.T
    lam = 0.5 * (lam + lam.T)
    gamma = jit @ grav
    mu_xdot = jit @ (bias - grav) - lam @ jdot_qdot
    return TaskSpace(jinv_t=jit, lam=lam, mu_xdot=mu_xdot, gamma=gamma)


def action_to_stiffness(action, k_low, k_high):
    """Affine map of a in [-1, 1]^3 onto [k_low, k_high] per axis (actions outside are clipped)."""
    a = jnp.clip(action, -1.0, 1.0)
    return k_low + 0.5 * (a + 1.0) * (k_high - k_low)


def _by_controller(controller, vic, fixed, pd):
    """The value for `controller`: chosen in Python for a name, by `where` for a traced index
    (all three branches are cheap array expressions, so computing them all costs nothing)."""
    if isinstance(controller, str):
        _check_controller(controller)
        return {"vic": vic, "fixed": fixed, "pd": pd}[controller]()
    idx = jnp.asarray(controller)
    return jnp.where(idx == 0, vic(), jnp.where(idx == 1, fixed(), pd()))


def impedance(controller, action, p: LawParams) -> Impedance:
    """K(t) = diag(k_x, k_y, k_z, k_r, k_r, k_r) and D(t) = xi K(t) (Eq. 3.4). `fixed` ignores
    the action and uses k_fixed on every axis."""

    def learned():
        return action_to_stiffness(action, p.k_low, p.k_high)

    def constant():
        return jnp.full((3,), p.k_fixed, dtype=jnp.result_type(action))

    k_trans = _by_controller(controller, learned, constant, learned)
    k = jnp.concatenate([k_trans, jnp.full((3,), p.k_rot, dtype=k_trans.dtype)])
    return Impedance(k=k, d=p.xi * k)


def control_wrench(controller, err, xdot, ts: TaskSpace, imp: Impedance):
    """W of the three controllers; err = x_d - x (position and orientation error), xdot = J qdot.

    vic, fixed: W = mu xdot + gamma + K (x_d - x) - D xdot   (Eq. 2.13)
    pd:         W = K (x_d - x) - D xdot                      (thesis "variable PD")
    """
    spring_damper = imp.k * err - imp.d * xdot

    def model_based():
        return ts.mu_xdot + ts.gamma + spring_damper

    def plain():
        return spring_damper

    return _by_controller(controller, model_based, model_based, plain)


def weight_wrench(phase: str, cube_mass, gravity: float = GRAVITY):
    """w_o of Eq. 3.2: the cube's weight m_o g e_z in the lift phase, zero in approach."""
    if phase not in PHASES:
        raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
    cube_mass = jnp.asarray(cube_mass)
    if phase == "approach":
        return jnp.zeros((6,), dtype=cube_mass.dtype)
    return jnp.zeros((6,), dtype=cube_mass.dtype).at[2].set(cube_mass * gravity)


def admittance_accel(wrench, err, xdot, w_o, p: LawParams):
    """xddot = M_d^-1 (W - K_ad (x - x_d) - D_ad xdot - w_o), D_ad = xi K_ad (Eq. 3.1, 3.2)."""
    return (wrench + p.k_ad * err - p.xi * p.k_ad * xdot - w_o) / p.m_d


def position_command(pos, vel, acc, dt, d_max, box_low, box_high):
    """p_c = p + pdot dt + 1/2 pddot dt^2 (Eq. 3.3), each axis's step clipped to +-d_max, then
    clipped to the workspace box."""
    step = jnp.clip(vel * dt + 0.5 * acc * dt**2, -d_max, d_max)
    return jnp.clip(pos + step, box_low, box_high)


def ik_dls(
    kinematics: Callable,
    q0,
    p_target,
    r_target,
    iters: int,
    damping: float = 1e-2,
    max_step: float = 0.5,
):
    """Damped-least-squares IK: q <- q + J^T (J J^T + lambda^2 I)^-1 e, a fixed number of times.

    kinematics(q) -> (p, R, J) with J the 6x6 geometric Jacobian; e = [p_target - p; phi] with
    phi the rotation vector from R to r_target, so the grasp orientation is held. A joint step
    is scaled down to at most max_step rad so far targets do not overshoot into another branch.
    """

    def body(q, _):
        p, r, jac = kinematics(q)
        err = jnp.concatenate([p_target - p, orientation_error(r, r_target)])
        dq = jac.T @ jnp.linalg.solve(jac @ jac.T + damping**2 * jnp.eye(6, dtype=jac.dtype), err)
        scale = jnp.minimum(1.0, max_step / (jnp.max(jnp.abs(dq)) + 1e-12))
        return q + scale * dq, None

    q, _ = jax.lax.scan(body, q0, None, length=iters)
    return q


def joint_torque(jac, wrench, torque_limit):
    """Torque interface: tau = J^T W, clipped to the joint torque limits (SPEC section 2)."""
    return jnp.clip(jac.T @ wrench, -torque_limit, torque_limit)


def _check_controller(controller: str) -> None:
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")


def admittance_position(
    controller,
    phase: str,
    action,
    err,
    xdot,
    ts: TaskSpace,
    pos,
    cube_mass,
    dt,
    box_low,
    box_high,
    p: LawParams,
):
    """The whole `admittance` interface up to IK: W (Eq. 2.13) -> xddot (Eq. 3.2) -> clipped
    position command (Eq. 3.3). Returns the TCP position command p_c (3,)."""
    imp = impedance(controller, action, p)
    w = control_wrench(controller, err, xdot, ts, imp)
    acc = admittance_accel(w, err, xdot, weight_wrench(phase, cube_mass), p)
    return position_command(pos, xdot[:3], acc[:3], dt, p.d_max, box_low, box_high)


def torque_command(controller, action, err, xdot, ts: TaskSpace, jac, torque_limit, p: LawParams):
    """The whole `torque` interface: tau = clip(J^T W) with W of Eq. 2.13; the cube's weight is
    not subtracted, it acts through the physics."""
    imp = impedance(controller, action, p)
    return joint_torque(jac, control_wrench(controller, err, xdot, ts, imp), torque_limit)
