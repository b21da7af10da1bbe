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


def stiffness_to_action(k, k_low, k_high):
    """The inverse of `action_to_stiffness` (unclipped): the action whose stiffness is k."""
    return 2.0 * (k - k_low) / (k_high - k_low) - 1.0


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


# ---- the law as the thesis's code ran it (SPEC section 2b) ------------------------------------
# Everything above is the law of the thesis's text (Eq. 2.13, 3.1-3.3) in SI units; the project
# names it "thesis_text". What follows is the law its appendix listings actually executed,
# "thesis_code": positions in centimetres, stiffness per centimetre, a 0.01 factor on the step,
# no 1/2 in it, and in the lift a K_a term of the opposite sign. Line references below are to the
# seed's appendix listings, each numbered from 1:
#   L2 = Listing 2, variable impedance reaching env (Appendix B)   phase "approach", vic
#   L3 = Listing 3, variable impedance lifting env (Appendix C)    phase "lift", vic
#   L4 = Listing 4, variable PD reaching env (Appendix D)          phase "approach", pd
#   L5 = Listing 5, variable PD lifting env (Appendix E)           phase "lift", pd
#   L6 = Listing 6, fixed impedance driver (Appendix F): the L2/L3 env stepped with one action
LAWS = ("thesis_text", "thesis_code")

# Metres to the code's position unit: x_m = 100 * (flange position) (L2:264, L3:301, L4:258,
# L5:301) and the goal is kept in cm (L2:197, L3:130-134). Velocities stay in m/s.
CM_PER_M = 100.0


class ThesisCodeParams(NamedTuple):
    """Floats of the thesis-code law (SPEC 2b); all may be traced. The phase-dependent fields
    have no default: take them from `thesis_code_params(phase)`. Units are the code's: K and K_a
    per cm of error (N/cm), D = eps K and D_a = eps K_a per m/s of velocity, lengths that the
    code adds to metres (step clip, box) in metres."""

    # -- phase-dependent (lift / approach) --
    k_high: float  # vic: K = k_high * a, a in [-1, 1] (L3:68 +-12, L2:67 +-6)
    k_pd_high: float  # pd: K = k_pd_high * a (L5:68 +-60, L4:65 +-6)
    eps: float  # D = eps K (L3:291, L2:254) and D_a = eps K_a (L3:84, L2:84): L3:82 10, L2:82 0.75
    t: float  # s, the step's time and the trajectory's duration (L3:86 0.2, L2:86 0.5)
    step_clip: float  # m, per-axis bound of the step (L3:337 +-0.2, L2:293 +-0.5)
    k_a_sign: float  # +1: b gets +K_a (x_d - x_m) (L2:286-287); -1: it gets -K_a (...) (L3:329-331)
    box_z_low: float  # m above grasp_z: lowest commanded z (see thesis_code_params)
    box_z_high: float  # m above grasp_z: highest commanded z
    # -- the same in every listing --
    # K at action -1 as a fraction of k_high (k_pd_high): the code's -1 is K = k_high a on
    # [-k_high, k_high]; 0 spans [0, k_high], try 3 of results/precision_lift/REPORT.md (a
    # departure from the code, env.code_k_range = "free")
    k_floor: float = -1.0
    k_fixed: float = 4.8  # per cm, the `fixed` controller's K on x, y, z (L6:31; = 480 N/m)
    k_rot: float = 1000.0  # rotational K (L2:253, L3:290, L4:247, L5:290)
    k_a: float = 1.0  # admittance K_a, per cm (L2:83, L3:83, L4:80, L5:83)
    m_d: float = 3.0  # admittance M_d = m_d I (L2:85, L3:85, L4:82, L5:85)
    step_scale: float = 0.01  # delta = 0.01 (xdot t + xddot t^2) (L2:292, L3:336, L4:278, L5:330)
    box_x_low: float = 0.29  # m (L2:62, L3:63, L4:61, L5:63)
    box_x_high: float = 0.60  # m (L2:61, L3:62, L4:60, L5:62)
    box_y_low: float = -0.22  # m (same lines)
    box_y_high: float = 0.22  # m (same lines)
    gravity: float = GRAVITY  # m/s^2, the lift's m_o g (L3:87, L5:87: 9.81)


# The flange height at which the code grasps the cube: reset moves the flange to z = 0.215 m in
# the robot base frame and closes the gripper there (L3:215, L5:215). The code's z bounds are
# absolute in that frame; written relative to this height they carry over to another scene.
_CODE_GRASP_Z = 0.215


def thesis_code_params(phase: str) -> ThesisCodeParams:
    """The code's constants for `phase` (SPEC 2b).

    lift (L3, L5): K in [-12, 12] per cm (vic) / [-60, 60] (pd), eps = 10, t = 0.2 s, step clip
    0.2 m, K_a subtracted as written (sign -1), z in [0.22, 0.50] m = grasp + [0.005, 0.285] m
    (L3:62-63 against the grasp height 0.215 m of L3:215).
    approach (L2, L4): K in [-6, 6] per cm (vic and pd), eps = 0.75, t = 0.5 s, step clip 0.5 m,
    K_a added (sign +1), z in [0.20, 0.40] m (L2:61-62, L4:60-61) = grasp + [-0.015, 0.185] m.
    """
    if phase == "lift":
        return ThesisCodeParams(
            k_high=12.0,  # L3:68
            k_pd_high=60.0,  # L5:68
            eps=10.0,  # L3:82, L5:82
            t=0.2,  # L3:86, L5:86
            step_clip=0.2,  # L3:337, L5:331
            k_a_sign=-1.0,  # L3:329 a = K_a xdm + D_a xdot; L3:331 b = W - m g - a (L5:322-324)
            box_z_low=0.22 - _CODE_GRASP_Z,  # L3:63, L5:63: 0.005 m above the grasp
            box_z_high=0.50 - _CODE_GRASP_Z,  # L3:62, L5:62: 0.285 m above the grasp
        )
    if phase == "approach":
        return ThesisCodeParams(
            k_high=6.0,  # L2:67
            k_pd_high=6.0,  # L4:65 (the +-60 of SPEC 2b is the PD lift's, L5:68)
            eps=0.75,  # L2:82, L4:79 (the text says 10)
            t=0.5,  # L2:86, L4:83
            step_clip=0.5,  # L2:293, L4:279
            k_a_sign=1.0,  # L2:286 a = K_a (-xdm) + D_a xdot; L2:287 b = W - a (L4:272-273)
            box_z_low=0.20 - _CODE_GRASP_Z,  # L2:62, L4:61: 0.015 m below the grasp
            box_z_high=0.40 - _CODE_GRASP_Z,  # L2:61, L4:60: 0.185 m above the grasp
        )
    raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")


def thesis_code_impedance(controller, action, p: ThesisCodeParams) -> Impedance:
    """K = diag(k_x, k_y, k_z, k_r, k_r, k_r) per cm and D = eps K, as the code builds them from
    its action (L3:290-291, L2:253-254). The code's policy outputs high * tanh(.), so the action
    a in [-1, 1]^3 maps to K = k_high a (vic) or k_pd_high a (pd); `fixed` is the vic env stepped
    with the constant action k_fixed = 4.8 on every axis (L6:31). Actions outside [-1, 1] are
    clipped; the code added its Gaussian exploration noise (sigma 0.1 per cm) after the range
    and did not clip it (TD3 listing, Listing 1, get_action). With p.k_floor = 0 (not the
    code's) the action spans [0, k_high] instead: K = k_high (a + 1) / 2."""

    def vic():
        return action_to_stiffness(action, p.k_floor * p.k_high, p.k_high)

    def fixed():
        return jnp.full((3,), p.k_fixed, dtype=jnp.result_type(action))

    def pd():
        return action_to_stiffness(action, p.k_floor * p.k_pd_high, p.k_pd_high)

    k_trans = _by_controller(controller, vic, fixed, pd)
    k = jnp.concatenate([k_trans, jnp.full((3,), p.k_rot, dtype=k_trans.dtype)])
    return Impedance(k=k, d=p.eps * k)


def thesis_code_wrench(controller, err_cm, xdot, ts: TaskSpace, imp: Impedance):
    """The code's phantom wrench (SPEC 2b), N.

    vic, fixed: W = mu xdot + gamma + K (x_d - x_m) - D xdot   (L3:321-326, L2:279-283)
    pd:         W = K (x_d - x_m) - D xdot                      (L5:318, L4:269)

    err_cm = x_d - x_m with the position rows in cm (the rotational rows are the orientation
    error; the code writes 0 for both orientations, L3:134/301, so its rotational error is
    always 0); xdot = J qdot in m/s and rad/s, not rescaled (L3:308). The formula is Eq. 2.13's;
    only the units of err and K differ, so this is `control_wrench` on the code's quantities."""
    return control_wrench(controller, err_cm, xdot, ts, imp)


def thesis_code_accel(phase: str, wrench, err_cm, xdot, cube_mass, p: ThesisCodeParams):
    """The code's admittance acceleration (SPEC 2b): xddot = b / M_d with

    lift:     b = W - m_o g e_z - (K_a (x_d - x_m) + D_a xdot)   (L3:329-332, L5:322-325)
    approach: b = W + K_a (x_d - x_m) - D_a xdot                 (L2:286-288, L4:272-274)

    i.e. b = W - w_o + k_a_sign K_a (x_d - x_m) - D_a xdot with D_a = eps K_a. Thesis Eq. 3.2
    has -K_ad (x^m - x_d), the approach's sign; the lift code's sign makes the admittance spring
    push away from the goal. w_o = m_o g e_z in the lift only, as in the code (L3:330)."""
    w_o = weight_wrench(phase, cube_mass, p.gravity)
    b = wrench - w_o + p.k_a_sign * p.k_a * err_cm - p.eps * p.k_a * xdot
    return b / p.m_d


def thesis_code_box(grasp_z, p: ThesisCodeParams):
    """(low, high) of the code's clip on the commanded position (L3:344, L2:299), in metres:
    x, y absolute, z relative to grasp_z (the controlled point's height when it grasps)."""
    grasp_z = jnp.asarray(grasp_z)
    low = jnp.stack(
        [jnp.asarray(p.box_x_low, grasp_z.dtype), jnp.asarray(p.box_y_low, grasp_z.dtype),
         grasp_z + p.box_z_low]
    )  # fmt: skip
    high = jnp.stack(
        [jnp.asarray(p.box_x_high, grasp_z.dtype), jnp.asarray(p.box_y_high, grasp_z.dtype),
         grasp_z + p.box_z_high]
    )  # fmt: skip
    return low, high


def thesis_code_step(pos, vel, acc, grasp_z, p: ThesisCodeParams):
    """The code's position command (SPEC 2b), metres:

    delta = 0.01 (xdot t + xddot t^2), each axis clipped to +-step_clip   (L3:335-337, L2:291-293)
    p_c = clip(pos + delta, box)                                         (L3:340-344, L2:295-299)

    pos is the position the code reads (the flange, Te of L3:298) in m; vel (m/s) and acc (the
    admittance output, in effect cm/s^2 since its spring terms act on cm) are the translational
    rows. The 0.01 turns the cm-based acceleration back into metres; it also scales the velocity
    term, which is in m/s already (a 100x smaller pass-through than Eq. 3.3's), and there is no
    1/2 of Eq. 3.3."""
    step = jnp.clip(p.step_scale * (vel * p.t + acc * p.t**2), -p.step_clip, p.step_clip)
    low, high = thesis_code_box(grasp_z, p)
    return jnp.clip(pos + step, low, high)


def _code_units(err):
    """SI error (6,) to the code's units: position rows x 100 (cm), rotational rows unchanged."""
    scale = jnp.array([CM_PER_M] * 3 + [1.0] * 3, dtype=jnp.result_type(err))
    return err * scale


def thesis_code_command(
    controller,
    phase: str,
    action,
    err,
    xdot,
    ts: TaskSpace,
    pos,
    cube_mass,
    grasp_z,
    p: ThesisCodeParams,
):
    """The whole thesis-code law up to IK (SPEC 2b), the counterpart of `admittance_position`:
    K, D from the action -> W (cm, per-cm K) -> xddot (lift K_a sign, m_o g) -> the 0.01-scaled,
    clipped, boxed step. err = x_d - x (6,) in SI, as `admittance_position` takes it; xdot = J
    qdot (6,); pos the controlled point (3,) in m; grasp_z its height at the grasp (m). Returns
    the position command p_c (3,) in metres. The rotational rows never reach p_c (M_d, the clip
    and the box are per axis), so the orientation error's units do not matter."""
    err_cm = _code_units(err)
    imp = thesis_code_impedance(controller, action, p)
    w = thesis_code_wrench(controller, err_cm, xdot, ts, imp)
    acc = thesis_code_accel(phase, w, err_cm, xdot, cube_mass, p)
    return thesis_code_step(pos, xdot[:3], acc[:3], grasp_z, p)
