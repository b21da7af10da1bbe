"""The law's model of the arm (`vicjax.arm_model`) against MJX's own quantities for the scene,
in float64, and against independent references (NumPy DH kinematics and gravity from the SPEC
table, finite differences).

One jitted MJX program (mjx.forward of 64 random arm states, float64, the fingers at the
model's grasp opening) is the oracle of every comparison; the model itself needs no MJX.
Tolerance 1e-6 relative: the model equals the scene up to the 9 significant digits its
inertias are written with (measured: M 6e-10, b 3e-10 relative), while each bug named below
moves the checked quantity by 1e-3 or more (the margins are asserted where a variant of the
model can be built: the gripper left out, fingers at another opening).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import arm_model, dynamics, kinematics, robot
from vicjax._mjx import mjx
from vicjax.env.engine_mjx import mjx_arm_state

from conftest import Q_HOME, SPEC_COM, SPEC_MASS, dh_frames, random_q

pytestmark = pytest.mark.xdist_group("arm_model")  # one worker compiles the oracle once

N_STATES = 64
REL = 1e-6


def _rel(a, b):
    """Largest |a - b| relative to the largest |b|, per state."""
    a, b = np.asarray(a), np.asarray(b)
    axes = tuple(range(1, a.ndim))
    return np.abs(a - b).max(axis=axes) / np.abs(b).max(axis=axes)


@pytest.fixture(scope="module")
def oracle():
    """(q, qdot, MJX's ArmState, the flange site's pose) over N_STATES states, the first at
    q_home; every finger joint at arm_model.GRASP_OPENING, the cube where the scene puts it."""
    rng = np.random.default_rng(0)
    q = np.concatenate([Q_HOME[None], random_q(rng, N_STATES - 1)])
    qdot = rng.normal(size=(N_STATES, 6)) * 1.5
    with jax.enable_x64(True):
        r = robot.load("torque")
        m = mjx.put_model(r.mj_model)
        qpos0 = jnp.asarray(r.mj_model.qpos0).at[r.finger_qpos].set(arm_model.GRASP_OPENING)

        def one(q, qd):
            qpos = qpos0.at[r.arm_qpos].set(q)
            qvel = jnp.zeros(r.mj_model.nv).at[r.arm_dof].set(qd)
            d = mjx.forward(m, mjx.make_data(m).replace(qpos=qpos, qvel=qvel))
            return mjx_arm_state(r, m, d), d.site_xpos[r.flange_site], d.site_xmat[r.flange_site]

        want, flange_p, flange_r = jax.device_get(jax.jit(jax.vmap(one))(q, qdot))
    return q, qdot, want, flange_p, np.asarray(flange_r).reshape(-1, 3, 3)


def _model(q, qdot, model=arm_model.UR5):
    with jax.enable_x64(True):
        return jax.device_get(
            jax.jit(jax.vmap(lambda a, b: arm_model.arm_state(a, b, model)))(
                jnp.asarray(q), jnp.asarray(qdot)
            )
        )


def test_mass_matrix_is_mjx_full_m(oracle):
    """M(q) = MJX's full_m (arm block) to 1e-6. Catches an inertia left in the link frame (not
    rotated to the world, or rotated as R^T I R), a centre of mass in the wrong DH frame, the
    armature left out (0.05-0.1 on the diagonal), and the gripper left out (asserted below)."""
    q, qdot, want, _, _ = oracle
    got = _model(q, qdot)
    assert _rel(got.mass, want.mass).max() < REL
    np.testing.assert_allclose(got.mass, np.swapaxes(got.mass, 1, 2), atol=1e-12)
    assert np.linalg.eigvalsh(got.mass).min() > 0


def test_bias_and_gravity_are_mjx_qfrc_bias(oracle):
    """b(q, qdot) = C qdot + g = MJX's qfrc_bias and g(q) = its value at rest, to 1e-6, with
    joint speeds of ~1.5 rad/s (the Coriolis part is 1-70% of b here). Catches a Coriolis or
    centrifugal term with the wrong sign or missing (the joint axis turning with the link
    before it, omega x I omega), gravity with the wrong sign, and g taken at the wrong
    velocity."""
    q, qdot, want, _, _ = oracle
    got = _model(q, qdot)
    assert _rel(got.grav, want.grav).max() < REL
    assert _rel(got.bias, want.bias).max() < REL
    coriolis = np.abs(want.bias - want.grav).max(1) / np.abs(want.bias).max(1)
    assert coriolis.max() > 0.3  # the velocity terms are really exercised
    flipped = 2 * want.grav - want.bias  # b with C qdot's sign flipped
    assert _rel(flipped, want.bias).min() > 100 * REL


def test_tcp_pose_jacobian_and_jdot_qdot_are_mjx(oracle):
    """The TCP pose, J = [J_v; J_w] and J-dot qdot equal MJX's site pose, mj_jac and jac_dot
    (1e-9 m, 1e-6 relative). Catches a column of J on the wrong joint axis or origin, the tool
    offset along the wrong flange axis, and J-dot qdot without the centrifugal omega x (omega x
    r) term or with the base's upward acceleration (the RNE's gravity trick) left in."""
    q, qdot, want, _, _ = oracle
    got = _model(q, qdot)
    np.testing.assert_allclose(got.pos, want.pos, atol=1e-9)
    np.testing.assert_allclose(got.rot, want.rot, atol=1e-9)
    assert _rel(got.jac, want.jac).max() < REL
    assert _rel(got.jdot_qdot, want.jdot_qdot).max() < REL


def test_the_gripper_and_the_grasp_opening_are_in_the_model(oracle):
    """The checks above would see the gripper left out: the bare arm's M and g differ from the
    scene's by far more than their tolerance. The fingers' opening matters much less (the
    approach runs with them open while the model keeps the grasp's): measured here."""
    q, qdot, want, _, _ = oracle
    bare = _model(q, qdot, arm_model.links(gripper=False))
    assert _rel(bare.mass, want.mass).min() > 1e3 * REL
    assert _rel(bare.grav, want.grav).max() > 1e3 * REL
    opened = _model(q, qdot, arm_model.links(opening=arm_model.STROKE / 2))
    drift = _rel(opened.mass, want.mass).max()
    assert 10 * REL < drift < 1e-2  # an open gripper: under 1% of M


def test_flange_matches_spec_check_value_and_numpy_dh(oracle):
    """SPEC section 1's check value at q_home and NumPy DH frames everywhere, on MJX's flange
    site: catches a DH row, a sign or the base rotation wrong in the scene or in
    vicjax.kinematics (the law's TCP is equal to MJX's by the test above)."""
    q, _, _, flange_p, flange_r = oracle
    np.testing.assert_allclose(flange_p[0], [0.48690, 0.10915, 0.43186], atol=1e-5)
    np.testing.assert_allclose(flange_r[0][:, 2], [0, 0, -1], atol=1e-6)
    for i in range(q.shape[0]):
        t6 = dh_frames(q[i])[-1]
        np.testing.assert_allclose(flange_p[i], t6[:3, 3], atol=1e-8)
        np.testing.assert_allclose(flange_r[i], t6[:3, :3], atol=1e-8)


def _numpy_gravity(q):
    """g(q) = sum_i m_i J_ci(q)^T (0, 0, 9.81) of the bare arm from the SPEC table."""
    frames = dh_frames(q)
    g = np.zeros(6)
    up = np.array([0.0, 0.0, 9.81])
    for i in range(6):
        c = frames[i + 1][:3, :3] @ SPEC_COM[i] + frames[i + 1][:3, 3]
        for j in range(i + 1):
            z, o = frames[j][:3, 2], frames[j][:3, 3]
            g[j] += SPEC_MASS[i] * np.cross(z, c - o) @ up
    return g


def test_bare_arm_gravity_is_the_spec_tables(rng):
    """An independent reference with no MuJoCo: the bare arm's g from the SPEC table. Catches
    a centre of mass read in the wrong DH frame in both the model and the scene generator
    (which share the numbers)."""
    q = random_q(rng, 16)
    got = _model(q, rng.normal(size=(16, 6)), arm_model.links(gripper=False))
    for i in range(16):
        ref = _numpy_gravity(q[i])
        np.testing.assert_allclose(got.grav[i], ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_jdot_qdot_is_the_time_derivative_of_j_qdot(rng):
    """J-dot qdot = d/dt (J(q + t qdot) qdot) at t = 0 by central differences: the model's own
    consistency, independent of MJX."""
    h = 1e-6
    for q in random_q(rng, 4):
        qd = rng.normal(size=6)
        with jax.enable_x64(True):
            s = arm_model.arm_state(jnp.asarray(q), jnp.asarray(qd))
            jp = kinematics.tcp_kinematics(jnp.asarray(q + h * qd))[2]
            jm = kinematics.tcp_kinematics(jnp.asarray(q - h * qd))[2]
        np.testing.assert_allclose(s.jdot_qdot, (jp - jm) @ qd / (2 * h), atol=1e-6)


def test_task_space_inertia_is_spd_and_the_inverse_of_j_minv_jt(oracle):
    """Lambda = J^-T M J^-1 from the model is symmetric positive definite and equals
    (J M^-1 J^T)^-1 away from singularities (the states avoid the wrist singularity)."""
    q, qdot, _, _, _ = oracle
    got = _model(q[:10], qdot[:10])
    with jax.enable_x64(True):
        for i in range(10):
            ts = dynamics.task_space(
                got.jac[i], got.mass[i], got.bias[i], got.grav[i], got.jdot_qdot[i], 1e-6
            )
            lam = np.asarray(ts.lam)
            assert np.linalg.eigvalsh(lam).min() > 0
            jm = got.jac[i] @ np.linalg.solve(got.mass[i], got.jac[i].T)
            np.testing.assert_allclose(lam, np.linalg.inv(jm), rtol=1e-5, atol=1e-6)
