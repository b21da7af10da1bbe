"""The robot module against independent references: NumPy DH kinematics and gravity from the
SPEC table, finite differences for J and J-dot qdot, and the law's own DH kinematics."""

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vicjax import kinematics, robot
from vicjax._mjx import mjx

from conftest import Q_HOME, SPEC_COM, SPEC_MASS, dh_frames, random_q

# one worker compiles this module's programs once (pytest-xdist --dist loadgroup)
pytestmark = pytest.mark.xdist_group("robot")

ASSETS = Path(__file__).resolve().parents[1] / "assets"


@pytest.fixture(scope="module")
def scene64():
    with jax.enable_x64(True):
        yield robot.load("torque")


def _forward(m, qpos, qvel=None):
    d = mjx.make_data(m).replace(qpos=qpos)
    if qvel is not None:
        d = d.replace(qvel=qvel)
    return mjx.forward(m, d)


@functools.cache
def _fwd64(r):
    """mjx.forward of the arm at joint angles q (float64): one program for the tests below."""
    return jax.jit(lambda q: _forward(r.model, jnp.asarray(r.mj_model.qpos0).at[r.arm_qpos].set(q)))


def test_flange_at_home_matches_spec(scene64):
    """SPEC section 1's check value: catches a DH row, a sign or the base rotation wrong."""
    r = scene64
    with jax.enable_x64(True):
        d = _fwd64(r)(jnp.asarray(Q_HOME))
    np.testing.assert_allclose(d.site_xpos[r.flange_site], [0.48690, 0.10915, 0.43186], atol=1e-5)
    z = np.asarray(d.site_xmat[r.flange_site]).reshape(3, 3)[:, 2]
    np.testing.assert_allclose(z, [0, 0, -1], atol=1e-6)


def test_flange_and_tcp_match_numpy_dh(scene64, rng):
    r = scene64
    with jax.enable_x64(True):
        fwd = _fwd64(r)
        for q in random_q(rng, 20):
            d = fwd(jnp.asarray(q))
            t6 = dh_frames(q)[-1]
            np.testing.assert_allclose(d.site_xpos[r.flange_site], t6[:3, 3], atol=1e-6)
            np.testing.assert_allclose(
                np.asarray(d.site_xmat[r.flange_site]).reshape(3, 3), t6[:3, :3], atol=1e-6
            )
            # the law's own kinematics (used by IK) equals the simulator's TCP
            p, rot, _ = kinematics.tcp_kinematics(jnp.asarray(q))
            np.testing.assert_allclose(p, d.site_xpos[r.tcp_site], atol=1e-9)
            np.testing.assert_allclose(
                rot, np.asarray(d.site_xmat[r.tcp_site]).reshape(3, 3), atol=1e-9
            )


def numpy_gravity(q):
    """g(q) = sum_i m_i J_ci(q)^T (0, 0, 9.81): the torque that holds the bare arm still."""
    frames = dh_frames(q)
    g = np.zeros(6)
    up = np.array([0.0, 0.0, 9.81])
    for i in range(6):
        c = frames[i + 1][:3, :3] @ SPEC_COM[i] + frames[i + 1][:3, 3]
        for j in range(i + 1):
            z, o = frames[j][:3, 2], frames[j][:3, 3]
            g[j] += SPEC_MASS[i] * np.cross(z, c - o) @ up
    return g


def test_gravity_matches_numpy_sum_over_spec_masses(rng):
    with jax.enable_x64(True):
        m = mjx.put_model(mujoco.MjModel.from_xml_path(str(ASSETS / "ur5.xml")))
        grav = jax.jit(lambda q, v: robot.gravity_torque(m, _forward(m, q, v)))
        for q in random_q(rng, 20):
            # a non-zero velocity must not leak into g
            g = np.asarray(grav(jnp.asarray(q), jnp.asarray(rng.normal(size=6))))
            ref = numpy_gravity(q)
            np.testing.assert_allclose(g, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())


@functools.cache
def _state_fn(r):
    def f(q, qd):
        qpos = jnp.asarray(r.mj_model.qpos0).at[r.arm_qpos].set(q)
        qvel = jnp.zeros(r.mj_model.nv).at[r.arm_dof].set(qd)
        return robot.arm_state(r, r.model, _forward(r.model, qpos, qvel))

    return jax.jit(f)


def test_jacobian_and_jdot_qdot_match_finite_differences(scene64, rng):
    r = scene64
    with jax.enable_x64(True):
        state = _state_fn(r)
        h = 1e-6
        for q in random_q(rng, 5):
            qd = rng.normal(size=6)
            s = state(jnp.asarray(q), jnp.asarray(qd))
            fd = np.zeros((6, 6))
            for k in range(6):
                dq = np.zeros(6)
                dq[k] = h
                sp, sm = (
                    state(jnp.asarray(q + dq), jnp.zeros(6)),
                    state(jnp.asarray(q - dq), jnp.zeros(6)),
                )
                fd[:3, k] = (np.asarray(sp.pos) - np.asarray(sm.pos)) / (2 * h)
                rel = np.asarray(sp.rot) @ np.asarray(sm.rot).T
                fd[3:, k] = np.asarray(kinematics.rotation_log(jnp.asarray(rel))) / (2 * h)
            np.testing.assert_allclose(s.jac, fd, atol=1e-6)
            # J-dot qdot = d/dt (J(q(t)) qdot) along q(t) = q + t qdot
            jp_ = np.asarray(state(jnp.asarray(q + h * qd), jnp.zeros(6)).jac)
            jm_ = np.asarray(state(jnp.asarray(q - h * qd), jnp.zeros(6)).jac)
            np.testing.assert_allclose(s.jdot_qdot, (jp_ - jm_) @ qd / (2 * h), atol=1e-5)
            # the law's analytic Jacobian agrees with the simulator's
            np.testing.assert_allclose(
                kinematics.tcp_kinematics(jnp.asarray(q))[2], s.jac, atol=1e-9
            )


def test_mass_matrix_and_lambda_spd(scene64, rng):
    from vicjax import dynamics

    r = scene64
    with jax.enable_x64(True):
        state = _state_fn(r)
        for q in random_q(rng, 10):
            s = state(jnp.asarray(q), jnp.asarray(rng.normal(size=6)))
            np.testing.assert_allclose(s.mass, np.asarray(s.mass).T, atol=1e-12)
            ts = dynamics.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, damping=1e-6)
            lam = np.asarray(ts.lam)
            np.testing.assert_allclose(lam, lam.T, atol=1e-9)
            assert np.linalg.eigvalsh(lam).min() > 0
            # Lambda = (J M^-1 J^T)^-1 away from singularities
            jm = np.asarray(s.jac) @ np.linalg.solve(np.asarray(s.mass), np.asarray(s.jac).T)
            np.testing.assert_allclose(lam, np.linalg.inv(jm), rtol=1e-5, atol=1e-6)


def test_cube_mass_fields_stay_consistent():
    r = robot.load("torque")
    m = robot.with_cube_mass(r, r.model, 3.0)
    b = r.cube_body
    ref = r.mj_model
    np.testing.assert_allclose(m.body_mass[b], 3.0)
    np.testing.assert_allclose(m.body_inertia[b], ref.body_inertia[b] * 3.0, rtol=1e-6)
    np.testing.assert_allclose(m.body_invweight0[b], ref.body_invweight0[b] / 3.0, rtol=1e-6)
    # what MuJoCo itself computes for a 3 kg cube
    ref3 = robot.load("torque").mj_model
    ref3.body_mass[b] = 3.0
    ref3.body_inertia[b] *= 3.0
    mujoco.mj_setConst(ref3, mujoco.MjData(ref3))
    np.testing.assert_allclose(m.body_invweight0[b], ref3.body_invweight0[b], rtol=1e-5)

    model, axes = robot.batched_cube_mass(r, np.array([1.0, 2.5, 4.0]), num_envs=3)
    assert model.body_mass.shape == (3, ref.nbody) and axes.body_mass == 0
    assert axes.body_pos is None
    np.testing.assert_allclose(model.body_mass[:, b], [1.0, 2.5, 4.0])


@pytest.mark.parametrize(
    "mass, n, match",
    [
        (np.array([1.0, 6.0]), 2, "in \\(0, 5\\]"),
        (np.array([0.0, 1.0]), 2, "in \\(0, 5\\]"),
        (np.array([-1.0]), 1, "in \\(0, 5\\]"),
        (np.array([1.0, np.nan]), 2, "in \\(0, 5\\]"),
        (np.ones(3), 4, "shape \\(3,\\)"),
        (np.ones((2, 2)), 2, "shape \\(2, 2\\)"),
    ],
)
def test_bad_cube_mass_refused(mass, n, match):
    r = robot.load("admittance")
    with pytest.raises(ValueError, match=match):
        robot.batched_cube_mass(r, mass, num_envs=n)


def test_bad_interface_and_scene_refused(tmp_path):
    with pytest.raises(ValueError, match="interface must be one of"):
        robot.load("velocity")
    with pytest.raises(FileNotFoundError, match="scene file not found"):
        robot.load("torque", scene=tmp_path / "missing.xml")


# Equivalence of vicjax's partial pipelines with MJX's own, on one grasped, moving state. Both
# sides of both comparisons are one jitted program (one CPU compile, shared by the two tests).

# The arm's joint velocities (rad/s) of the equivalence state: non-zero so that cvel, cdof_dot
# and the Coriolis part of the bias are non-zero, and the cube and fingers are in contact.
_QDOT = np.array([0.4, -0.3, 0.5, -0.6, 0.7, -0.8])


def _fixed_ctrl(r):
    """A ctrl vector with every arm motor driven (within its range) and the fingers closed."""
    u = np.zeros(r.mj_model.nu, np.float32)
    u[r.arm_act] = [5.0, -8.0, 6.0, 1.5, -1.0, 0.5]
    return jnp.asarray(u)


@pytest.fixture(scope="module")
def equivalence():
    """(robot, numpy outputs) of one program holding both sides of both comparisons, in
    float32 (x64 off even if a module fixture such as scene64 left it on)."""
    with jax.enable_x64(False):
        return _equivalence_outputs()


def _equivalence_outputs():
    r = robot.load("torque")
    m = r.model
    u_fixed = _fixed_ctrl(r)

    def control(d):
        # a fixed ctrl vector plus gravity compensation read from d: the fixed part is the
        # plain ctrl case; the bias part is right only if d's kinematics and velocities are
        # this step's own (d0 below has them all zero, so a stale read is off by g(q))
        return u_fixed.at[r.arm_act].add(d.qfrc_bias[r.arm_dof])

    def program(qpos, qvel):
        d0 = mjx.make_data(m).replace(qpos=qpos, qvel=qvel)  # every derived field stale (zero)
        fwd = mjx.forward(m, d0)
        part = robot.refresh_arm(m, d0)
        u = control(fwd)
        ref = mjx.step(m, d0.replace(ctrl=u))
        got = robot.controlled_step(m, d0, control)
        return {
            "fwd": fwd,
            "part": part,
            "fwd_state": robot.arm_state(r, m, fwd),
            "part_state": robot.arm_state(r, m, part),
            "fwd_full_m": mjx.full_m(m, fwd),
            "part_full_m": mjx.full_m(m, part),
            "u": u,
            "u_stale": control(d0),
            "ref": ref,
            "got": got,
        }

    qpos = robot.grasp_qpos(r, jnp.asarray(Q_HOME, jnp.float32))
    qvel = jnp.zeros(r.mj_model.nv, jnp.float32).at[r.arm_dof].set(_QDOT.astype(np.float32))
    out = jax.device_get(jax.jit(program)(qpos, qvel))
    return r, out


def test_controlled_step_equals_mjx_step_with_that_ctrl(equivalence):
    """controlled_step(m, d, control) is mjx.step(m, d.replace(ctrl=u)) for the ctrl u that
    control gives on this step's fresh data. Catches controlled_step skipping or reordering a
    stage (no constraint solve: the fingers' grip forces vanish; no actuation: the motors do
    nothing; Euler instead of the scene's implicitfast), and computing ctrl from stale
    kinematics (control called before fwd_position / fwd_velocity sees a zero bias here)."""
    r, out = equivalence
    ref, got = out["ref"], out["got"]
    fwd = out["fwd"]
    # the state exercises what the test is about: contacts active, the law's input fresh
    dt = r.timestep
    assert np.abs(fwd.qfrc_constraint).max() > 1.0
    assert dt * np.abs(fwd.qacc - fwd.qacc_smooth).max() > 1e-2  # qvel change from the solve
    assert np.abs(out["u"] - out["u_stale"]).max() > 1.0  # the gravity term, N m
    # the ctrl controlled_step applied is the one computed from fresh data
    np.testing.assert_allclose(got.ctrl, out["u"], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(got.qfrc_actuator, ref.qfrc_actuator, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(got.qfrc_constraint, ref.qfrc_constraint, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(got.qpos, ref.qpos, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got.qvel, ref.qvel, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(got.time, ref.time, rtol=0, atol=0)


def test_refresh_arm_gives_what_arm_state_reads_as_forward(equivalence):
    """refresh_arm(m, d) matches mjx.forward(m, d) on every field arm_state reads, and
    arm_state's outputs agree. Catches refresh_arm dropping a stage: no com_vel (cvel and
    cdof_dot stay zero, so J-dot qdot and the Coriolis bias vanish), no crb (M stale), no
    com_pos (subtree_com, cdof and the Jacobian wrong), no rne (bias stale)."""
    r, out = equivalence
    fwd, part = out["fwd"], out["part"]
    assert np.abs(fwd.cvel).max() > 0.1 and np.abs(fwd.cdof_dot).max() > 0.1  # arm moving
    for field in (
        "site_xpos",
        "site_xmat",
        "xpos",
        "xmat",
        "subtree_com",
        "cdof",
        "cdof_dot",
        "cvel",
        "qfrc_bias",
    ):
        np.testing.assert_allclose(
            getattr(part, field), getattr(fwd, field), rtol=1e-6, atol=1e-6, err_msg=field
        )
    np.testing.assert_allclose(out["part_full_m"], out["fwd_full_m"], rtol=1e-6, atol=1e-6)
    want, have = out["fwd_state"], out["part_state"]
    for field in robot.ArmState._fields:
        np.testing.assert_allclose(
            getattr(have, field), getattr(want, field), rtol=1e-6, atol=1e-6, err_msg=field
        )
    assert np.abs(want.jdot_qdot).max() > 1e-3
    assert np.abs(want.bias - want.grav).max() > 1e-3  # Coriolis part present
