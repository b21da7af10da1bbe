"""The control law's own model of the UR5 with its gripper (SPEC section 2): pure JAX, no MuJoCo.

Owns the arm's inertial parameters (SPEC section 1: link masses and centres of mass, the
solid-cylinder inertia approximations, the reflected rotor inertia, the gripper's palm and
fingers) and the quantities the law reads from them for one arm state (q, qdot):

- the TCP pose and geometric Jacobian J = [J_v; J_w] (from `vicjax.kinematics`),
- J-dot qdot, the TCP's acceleration with qddot = 0,
- the joint-space inertia M(q) (armature included),
- b(q, qdot) = C(q, qdot) qdot + g(q) and g(q).

The thesis took these from a toolbox's model of the UR5, not from its simulator, as a real
robot's controller must; here too the law never reads the physics engine's internals, so it is
the same law whichever engine (MJX or C MuJoCo) steps the world. `assets/generate.py` writes
these very numbers into the scene, and the tests check in float64 that M, b, g and J equal what
MJX computes for that scene (full_m, qfrc_bias, the TCP Jacobian) to 1e-6 relative.

The model: six rigid links on the standard-DH chain; the gripper (palm and both fingers) is part
of link 6, with each finger at the grasp opening (its pad's inner face on the 5 cm cube's face);
the cube is never in it (the law does not know the mass it carries). Everything is expressed in
the world (= base_link) frame; link i's centre of mass and inertia are given in DH frame i.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vicjax.kinematics import TOOL_LENGTH, UR5_A, UR5_ALPHA, UR5_D, dh_transform

GRAVITY = 9.81  # m/s^2, the scene's |g| (MuJoCo's default gravity, -z)

# ---- SPEC section 1: the UR5 (CB-series) links -------------------------------------------------
LINK_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)  # kg
LINK_COM = (  # m, in DH frame i
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.11993, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)
# UR publishes no inertia tensors for the CB3 UR5: each link is a solid cylinder around its
# centre of mass, (radius m, length m, axis in DH frame i). Radii and lengths follow the UR5's
# outer shell; the long links (2, 3) lie along x_i, links 1, 4, 5 along y_i (the previous
# joint's axis), the wrist-3 flange disc along z_6.
CYLINDERS = (
    (0.060, 0.150, "y"),
    (0.060, 0.425, "x"),
    (0.050, 0.392, "x"),
    (0.045, 0.120, "y"),
    (0.045, 0.120, "y"),
    (0.0375, 0.045, "z"),
)
# Reflected rotor inertia of a ~100:1 harmonic drive (rotor ~1e-5 kg m^2 x 101^2 ~ 0.1), kg m^2.
ARMATURE = (0.1, 0.1, 0.1, 0.05, 0.05, 0.05)

# ---- the gripper (SPEC section 1), in DH frame 6 (the flange) --------------------------------
STROKE = 0.085  # m, the largest opening between the pads
PAD_HALF = (0.015, 0.005, 0.02)  # pad half sizes: along flange x, closing axis y, tool axis z
PALM_HALF = (0.035, 0.06, 0.03)  # m; the palm box sits on the flange
PALM_MASS = 0.7  # kg
FINGER_MASS = 0.1  # kg
FINGER_COM_Z = -0.03  # m, a finger's centre of mass below its body origin (at the TCP depth)
FINGER_INERTIA = (4e-5, 4e-5, 1e-5)  # kg m^2, diagonal in the flange's axes
CUBE_HALF = 0.025  # m, the 5 cm cube's half size
# Each finger joint is its pad's inner face's distance from the centre line; in a grasp the
# pads rest on the cube's faces.
GRASP_OPENING = CUBE_HALF


def cylinder_inertia(mass: float, radius: float, length: float, axis: str) -> np.ndarray:
    """Inertia of a solid cylinder about its centre, in the frame its `axis` is named in."""
    axial = mass * radius**2 / 2.0
    trans = mass * (3.0 * radius**2 + length**2) / 12.0
    diag = {"x": (axial, trans, trans), "y": (trans, axial, trans), "z": (trans, trans, axial)}
    return np.diag(diag[axis])


def box_inertia(mass: float, half) -> tuple[float, float, float]:
    """Diagonal inertia of a solid box of half sizes `half` about its centre."""
    x, y, z = (2 * h for h in half)
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def _combine(parts):
    """(mass, centre, inertia about the centre) of rigid parts given as (m, c, I about c)."""
    mass = sum(m for m, _, _ in parts)
    centre = sum(m * np.asarray(c) for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = np.asarray(c) - centre
        inertia += i + m * (d @ d * np.eye(3) - np.outer(d, d))  # parallel axis
    return mass, centre, inertia


def gripper_parts(opening: float = GRASP_OPENING):
    """The palm and both fingers as (mass, centre, inertia about the centre) in DH frame 6,
    each finger joint at `opening` (the scene's finger body sits at the TCP depth, offset by the
    pad's half thickness; its joint slides it outward along +-y_6)."""
    palm = (PALM_MASS, (0.0, 0.0, PALM_HALF[2]), np.diag(box_inertia(PALM_MASS, PALM_HALF)))
    fingers = [
        (
            FINGER_MASS,
            (0.0, sign * (PAD_HALF[1] + opening), TOOL_LENGTH + FINGER_COM_Z),
            np.diag(FINGER_INERTIA),
        )
        for sign in (1.0, -1.0)
    ]
    return [palm, *fingers]


class Links(NamedTuple):
    """The six links' inertial parameters, each in its DH frame (link i+1 in DH frame i+1)."""

    mass: np.ndarray  # (6,) kg
    com: np.ndarray  # (6, 3) m, centre of mass
    inertia: np.ndarray  # (6, 3, 3) kg m^2, about the centre of mass
    armature: np.ndarray  # (6,) kg m^2, reflected rotor inertia on each joint


def links(opening: float = GRASP_OPENING, gripper: bool = True) -> Links:
    """The UR5's links, link 6 carrying the gripper (palm and fingers at `opening`) as one
    rigid body; gripper=False gives the bare arm."""
    masses, coms, inertias = [], [], []
    for i in range(6):
        radius, length, axis = CYLINDERS[i]
        part = (LINK_MASS[i], LINK_COM[i], cylinder_inertia(LINK_MASS[i], radius, length, axis))
        if i == 5 and gripper:
            part = _combine([part, *gripper_parts(opening)])
        masses.append(part[0])
        coms.append(part[1])
        inertias.append(part[2])
    return Links(np.array(masses), np.array(coms), np.array(inertias), np.array(ARMATURE))


UR5 = links()  # the law's model: the UR5 with its gripper closed on a cube


class ArmState(NamedTuple):
    """What the control law reads for one arm (world frame, SI units)."""

    q: jax.Array  # (6,)
    qdot: jax.Array  # (6,)
    pos: jax.Array  # (3,) TCP position
    rot: jax.Array  # (3, 3) TCP orientation
    jac: jax.Array  # (6, 6) [J_v; J_w] of the TCP over the arm joints
    jdot_qdot: jax.Array  # (6,)
    mass: jax.Array  # (6, 6) joint-space inertia M (armature included)
    bias: jax.Array  # (6,) b = C qdot + g
    grav: jax.Array  # (6,) g


def _frames(q):
    """World poses T_0 .. T_6 of the DH frames (T_0 = UR's DH base in base_link)."""
    t = jnp.diag(jnp.array([-1.0, -1.0, 1.0, 1.0], dtype=q.dtype))
    frames = [t]
    for i in range(6):
        t = t @ dh_transform(q[i], UR5_A[i], UR5_D[i], UR5_ALPHA[i])
        frames.append(t)
    return jnp.stack(frames)


def arm_state(q, qdot, model: Links = UR5) -> ArmState:
    """The law's inputs for joint angles q (6,) and velocities qdot (6,) of the arm `model`.

    M = sum_i m_i J_ci^T J_ci + J_wi^T I_i J_wi + diag(armature), with J_ci the Jacobian of link
    i's centre of mass and I_i its inertia in the world frame (columns j > i zero); g_j =
    sum_i m_i |g| (J_ci)_{z, j}; b by recursive Newton-Euler with qddot = 0 and the base
    accelerating upward at |g| (which adds gravity to every link at once); J-dot qdot is the
    TCP's acceleration in that same forward pass, less the base's."""
    dtype = q.dtype
    t = _frames(q)
    rot6 = t[6, :3, :3]
    z = t[:6, :3, 2]  # joint j+1 turns about z_j ...
    o = t[:6, :3, 3]  # ... through o_j
    r_link = t[1:, :3, :3]  # link i+1 sits in DH frame i+1
    com = jnp.einsum("lab,lb->la", r_link, jnp.asarray(model.com, dtype)) + t[1:, :3, 3]
    inertia = jnp.einsum("lab,lbc,ldc->lad", r_link, jnp.asarray(model.inertia, dtype), r_link)
    mass = jnp.asarray(model.mass, dtype)
    pos = t[6, :3, 3] + TOOL_LENGTH * rot6[:, 2]

    # Jacobians of the centres of mass: column j of link l is z_j x (c_l - o_j) for j <= l
    below = jnp.tril(jnp.ones((6, 6), dtype))  # [l, j]: joint j moves link l
    jv = jnp.cross(z[None, :, :], com[:, None, :] - o[None, :, :]) * below[..., None]  # (l, j, 3)
    jw = z[None, :, :] * below[..., None]
    m_joint = jnp.einsum("l,lja,lka->jk", mass, jv, jv) + jnp.einsum(
        "lja,lab,lkb->jk", jw, inertia, jw
    )
    m_joint = m_joint + jnp.diag(jnp.asarray(model.armature, dtype))
    grav = GRAVITY * jnp.einsum("l,lj->j", mass, jv[..., 2])

    jac = jnp.concatenate([jnp.cross(z, pos[None] - o).T, z.T], axis=0)
    bias, tcp_acc = _newton_euler(qdot, z, o, t[1:, :3, 3], com, inertia, mass, pos)
    up = jnp.zeros((3,), dtype).at[2].set(GRAVITY)
    jdot_qdot = jnp.concatenate([tcp_acc[0] - up, tcp_acc[1]])
    return ArmState(
        q=q,
        qdot=qdot,
        pos=pos,
        rot=rot6,
        jac=jac,
        jdot_qdot=jdot_qdot,
        mass=0.5 * (m_joint + m_joint.T),
        bias=bias,
        grav=grav,
    )


def _newton_euler(qdot, z, o, o_next, com, inertia, mass, tcp):
    """b = C qdot + g by recursive Newton-Euler in the world frame, qddot = 0, the base
    accelerating upward at |g|; also ((linear, angular) acceleration of the TCP) from the same
    forward pass. z, o: (6, 3) joint axes and points; o_next: (6, 3) each link's far frame
    origin (DH frame i+1), where the next joint acts."""
    dtype = qdot.dtype
    omega = jnp.zeros((3,), dtype)
    alpha = jnp.zeros((3,), dtype)
    acc = jnp.zeros((3,), dtype).at[2].set(GRAVITY)  # of o_0
    links = []
    for i in range(6):
        spin = z[i] * qdot[i]
        alpha = alpha + jnp.cross(omega, spin)  # the joint axis turns with the link before it
        omega = omega + spin

        def point_acc(x, i=i, acc=acc, omega=omega, alpha=alpha):
            r = x - o[i]
            return acc + jnp.cross(alpha, r) + jnp.cross(omega, jnp.cross(omega, r))

        links.append((omega, alpha, point_acc(com[i])))
        if i == 5:
            tcp_acc = (point_acc(tcp), alpha)  # the TCP is fixed in link 6
        acc = point_acc(o_next[i])
    force = jnp.zeros((3,), dtype)  # the wrench the outer links need, its moment about the
    moment = jnp.zeros((3,), dtype)  # point of the joint last summed (o_next of this link)
    tau = [None] * 6
    for i in reversed(range(6)):
        omega, alpha, a_com = links[i]
        f_link = mass[i] * a_com
        n_link = inertia[i] @ alpha + jnp.cross(omega, inertia[i] @ omega)
        # moments about o_i (joint i+1's point): the link's own, then the outer links' wrench
        # carried from o_next[i] to o_i
        moment = (
            n_link + jnp.cross(com[i] - o[i], f_link) + moment + jnp.cross(o_next[i] - o[i], force)
        )
        force = f_link + force
        tau[i] = jnp.dot(z[i], moment)
    return jnp.stack(tau), tcp_acc
