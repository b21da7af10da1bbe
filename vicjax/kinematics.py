"""UR5 forward kinematics as pure array functions (SPEC section 1), and SO(3) helpers.

Owns the standard-DH geometry of the CB-series UR5 and the tool offset. The MuJoCo model in
`assets/` is generated from these same numbers (`assets/generate.py` imports them), so the IK
inside the control law and the simulator agree by construction; tests check that they do.
No MuJoCo import: this module is used inside jitted control laws.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

# Standard DH (a, d, alpha) of joints 1..6, SPEC section 1.
UR5_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
UR5_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
UR5_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
# Flange (DH frame 6) to the TCP, along the flange's z axis (m).
TOOL_LENGTH = 0.15
Q_HOME = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, math.pi / 2)


def dh_transform(theta, a, d, alpha):
    """The standard-DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) (4, 4)."""
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    zero, one = jnp.zeros_like(theta), jnp.ones_like(theta)
    return jnp.stack(
        [
            jnp.stack([ct, -st * ca, st * sa, a * ct]),
            jnp.stack([st, ct * ca, -ct * sa, a * st]),
            jnp.stack([zero, zero + sa, zero + ca, zero + d]),
            jnp.stack([zero, zero, zero, one]),
        ]
    )


def flange_pose(q):
    """4x4 pose of DH frame 6 in the world (= base_link) frame for joint angles q (6,)."""
    # base_link is UR's DH base frame rotated by pi about z.
    t = jnp.diag(jnp.array([-1.0, -1.0, 1.0, 1.0], dtype=q.dtype))
    for i in range(6):
        t = t @ dh_transform(q[i], UR5_A[i], UR5_D[i], UR5_ALPHA[i])
    return t


def tcp_pose(q, tool_length: float = TOOL_LENGTH):
    """(position (3,), rotation (3, 3)) of the TCP: the flange moved tool_length along its z."""
    t = flange_pose(q)
    r = t[:3, :3]
    return t[:3, 3] + tool_length * r[:, 2], r


def skew(v):
    z = jnp.zeros_like(v[0])
    return jnp.array([[z, -v[2], v[1]], [v[2], z, -v[0]], [-v[1], v[0], z]])


def rotation_log(r):
    """Rotation vector (axis * angle) of a rotation matrix; stable near 0, valid below pi."""
    cos = jnp.clip((jnp.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = jnp.arccos(cos)
    vee = jnp.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sin = jnp.sin(angle)
    # angle / (2 sin angle) -> 1/2 + angle^2/12 as angle -> 0
    small = angle < 1e-4
    scale = jnp.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * jnp.where(small, 1.0, sin)))
    return scale * vee


def orientation_error(r, r_des):
    """Rotation vector phi, in the world frame, that turns r into r_des (phi = log(r_des r^T))."""
    return rotation_log(r_des @ r.T)


def tcp_kinematics(q, tool_length: float = TOOL_LENGTH):
    """TCP position (3,), rotation (3, 3) and geometric Jacobian (6, 6) = [J_v; J_w].

    Column i is [z_{i-1} x (p - o_{i-1}); z_{i-1}], with z_{i-1}, o_{i-1} the axis and origin of
    DH frame i-1 (joint i turns about z_{i-1}), all in the world frame.
    """
    t = jnp.diag(jnp.array([-1.0, -1.0, 1.0, 1.0], dtype=q.dtype))
    axes, origins = [], []
    for i in range(6):
        axes.append(t[:3, 2])
        origins.append(t[:3, 3])
        t = t @ dh_transform(q[i], UR5_A[i], UR5_D[i], UR5_ALPHA[i])
    r = t[:3, :3]
    p = t[:3, 3] + tool_length * r[:, 2]
    z = jnp.stack(axes)
    o = jnp.stack(origins)
    jv = jnp.cross(z, p[None, :] - o)
    return p, r, jnp.concatenate([jv.T, z.T], axis=0)
