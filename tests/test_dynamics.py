"""Control-law identities of SPEC section 2 on constructed inputs (no simulator needed)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import dynamics as dyn
from vicjax import kinematics

from conftest import Q_HOME

P = dyn.LawParams()
BOX_LO = jnp.array([0.30, -0.22, 0.02])
BOX_HI = jnp.array([0.70, 0.22, 0.47])


def _inputs(seed, zero_motion=False):
    """A random but physical arm state: SPD M, a regular J, b = C qdot + g."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    mass = jnp.asarray(a @ a.T + 6 * np.eye(6), jnp.float32)
    jac = jnp.asarray(rng.normal(size=(6, 6)) + 3 * np.eye(6), jnp.float32)
    grav = jnp.asarray(rng.normal(size=6) * 10, jnp.float32)
    if zero_motion:
        bias, jdq, xdot = grav, jnp.zeros(6), jnp.zeros(6)
    else:
        bias = grav + jnp.asarray(rng.normal(size=6), jnp.float32)
        jdq = jnp.asarray(rng.normal(size=6), jnp.float32)
        xdot = jnp.asarray(rng.normal(size=6), jnp.float32)
    err = jnp.asarray(rng.normal(size=6) * 0.1, jnp.float32)
    action = jnp.asarray(rng.uniform(-1, 1, size=3), jnp.float32)
    return mass, jac, bias, grav, jdq, xdot, err, action


def test_task_space_terms_match_definitions():
    mass, jac, bias, grav, jdq, *_ = _inputs(0)
    ts = dyn.task_space(jac, mass, bias, grav, jdq, damping=1e-6)
    jinv = np.linalg.inv(np.asarray(jac, np.float64))
    lam = jinv.T @ np.asarray(mass, np.float64) @ jinv
    np.testing.assert_allclose(ts.lam, lam, rtol=2e-4, atol=1e-4)
    np.testing.assert_allclose(ts.gamma, jinv.T @ np.asarray(grav), rtol=2e-4, atol=1e-4)
    mu = jinv.T @ np.asarray(bias - grav) - lam @ np.asarray(jdq)
    np.testing.assert_allclose(ts.mu_xdot, mu, rtol=2e-4, atol=1e-4)


def test_zero_error_zero_velocity_is_pure_model_compensation():
    mass, jac, bias, grav, jdq, xdot, _, action = _inputs(1, zero_motion=True)
    ts = dyn.task_space(jac, mass, bias, grav, jdq)
    zero = jnp.zeros(6)
    for ctrl in ("vic", "fixed"):
        imp = dyn.impedance(ctrl, action, P)
        np.testing.assert_allclose(
            dyn.control_wrench(ctrl, zero, xdot, ts, imp), ts.gamma, atol=1e-5
        )
    imp = dyn.impedance("pd", action, P)
    np.testing.assert_array_equal(dyn.control_wrench("pd", zero, xdot, ts, imp), zero)
    # and J^T W = g: the torque interface then exactly holds the arm against gravity
    tau = dyn.joint_torque(jac, ts.gamma, jnp.full(6, 1e6))
    np.testing.assert_allclose(tau, grav, rtol=1e-4, atol=1e-4)


def test_controllers_differ_only_where_specified():
    mass, jac, bias, grav, jdq, xdot, err, action = _inputs(2)
    ts = dyn.task_space(jac, mass, bias, grav, jdq)
    imp = dyn.impedance("vic", action, P)
    w_vic = dyn.control_wrench("vic", err, xdot, ts, imp)
    w_pd = dyn.control_wrench("pd", err, xdot, ts, imp)
    # float32: the difference of two ~|K e| sized numbers carries ~eps * |K e| of rounding
    tol = 1e-5 * float(jnp.max(jnp.abs(w_pd)))
    np.testing.assert_allclose(w_vic - w_pd, ts.mu_xdot + ts.gamma, rtol=1e-5, atol=tol)
    np.testing.assert_allclose(w_pd, imp.k * err - P.xi * imp.k * xdot, rtol=1e-6)


def test_fixed_ignores_action():
    a = dyn.impedance("fixed", jnp.array([-1.0, 0.3, 1.0]), P)
    b = dyn.impedance("fixed", jnp.array([0.9, -0.9, 0.0]), P)
    np.testing.assert_array_equal(a.k, b.k)
    np.testing.assert_allclose(a.k, [480, 480, 480, P.k_rot, P.k_rot, P.k_rot])


def test_traced_controller_index_equals_the_named_controller():
    """One program for vic, fixed and pd: a traced index selects exactly the named law."""
    mass, jac, bias, grav, jdq, xdot, err, action = _inputs(3)
    ts = dyn.task_space(jac, mass, bias, grav, jdq)
    limit = jnp.full(6, 1e6)  # no clipping, so the three laws stay apart

    @jax.jit
    def by_index(idx):
        return dyn.torque_command(idx, action, err, xdot, ts, jac, limit, P)

    for i, name in enumerate(dyn.CONTROLLERS):
        want = dyn.torque_command(name, action, err, xdot, ts, jac, limit, P)
        np.testing.assert_array_equal(by_index(jnp.int32(i)), want)
    assert by_index._cache_size() == 1
    # the three really differ, so the check above could fail
    outs = [np.asarray(by_index(jnp.int32(i))) for i in range(3)]
    assert not np.allclose(outs[0], outs[1]) and not np.allclose(outs[0], outs[2])


def test_action_map_endpoints_shapes_and_signs():
    p = P._replace(k_low=100.0, k_high=1200.0, xi=0.5)
    lo = dyn.impedance("vic", -jnp.ones(3), p)
    hi = dyn.impedance("vic", jnp.ones(3), p)
    np.testing.assert_allclose(lo.k[:3], 100.0)
    np.testing.assert_allclose(hi.k[:3], 1200.0)
    mid = dyn.impedance("vic", jnp.zeros(3), p)
    np.testing.assert_allclose(mid.k[:3], 650.0)
    assert lo.k.shape == lo.d.shape == (6,)
    np.testing.assert_allclose(hi.d, 0.5 * hi.k)
    assert np.all(np.asarray(hi.k) > 0) and np.all(np.asarray(hi.d) > 0)
    # out-of-range actions saturate instead of extrapolating
    np.testing.assert_allclose(dyn.impedance("vic", 5 * jnp.ones(3), p).k[:3], 1200.0)
    # the thesis's symmetric range: a = 0 means zero stiffness, a = -1 a negative one
    np.testing.assert_allclose(dyn.impedance("vic", jnp.zeros(3), P).k[:3], 0.0)
    np.testing.assert_allclose(dyn.impedance("vic", -jnp.ones(3), P).k[:3], -1200.0)


def test_weight_term_present_in_lift_absent_in_approach():
    w_lift = dyn.weight_wrench("lift", 3.0)
    np.testing.assert_allclose(w_lift, [0, 0, 3.0 * 9.81, 0, 0, 0], rtol=1e-6)
    np.testing.assert_array_equal(dyn.weight_wrench("approach", 3.0), jnp.zeros(6))
    w = jnp.ones(6)
    err = jnp.zeros(6)
    xdot = jnp.zeros(6)
    a_lift = dyn.admittance_accel(w, err, xdot, w_lift, P)
    a_app = dyn.admittance_accel(w, err, xdot, dyn.weight_wrench("approach", 3.0), P)
    np.testing.assert_allclose(a_app - a_lift, w_lift / P.m_d, rtol=1e-6)
    with pytest.raises(ValueError, match="phase must be one of"):
        dyn.weight_wrench("place", 1.0)


def test_admittance_energy_decays():
    """With W = 0 the admittance is M_d xdd + D_ad xd + K_ad (x - x_d) = 0: its energy
    E = 1/2 M_d xd^2 + 1/2 K_ad e^2 never grows, and is conserved without damping."""

    def energy_trace(p, steps=20000, h=1e-3):
        def step(c, _):
            e, v = c  # e = x - x_d
            acc = dyn.admittance_accel(jnp.zeros(6), -e, v, jnp.zeros(6), p)
            v = v + h * acc
            e = e + h * v
            return (e, v), 0.5 * p.m_d * jnp.sum(v**2) + 0.5 * p.k_ad * jnp.sum(e**2)

        _, es = jax.lax.scan(step, (jnp.full(6, 0.1), jnp.zeros(6)), None, length=steps)
        return np.asarray(es)

    damped = energy_trace(P._replace(xi=0.5))
    assert np.all(np.diff(damped) <= 1e-9) and damped[-1] < 0.05 * damped[0]
    free = energy_trace(P._replace(xi=0.0))
    assert np.ptp(free) < 2e-3 * free[0]


def test_position_command_step_and_workspace_clipping():
    pos = jnp.array([0.5, 0.0, 0.2])
    # a huge acceleration is limited to d_max per axis
    pc = dyn.position_command(
        pos, jnp.zeros(3), jnp.array([100.0, -100.0, 1.0]), 0.2, 0.05, BOX_LO, BOX_HI
    )
    np.testing.assert_allclose(pc, [0.55, -0.05, 0.2 + 0.5 * 0.04], atol=1e-6)
    # the box wins over the step
    pc = dyn.position_command(
        jnp.array([0.69, 0.21, 0.03]),
        jnp.zeros(3),
        jnp.array([100.0, 100.0, -100.0]),
        0.2,
        0.2,
        BOX_LO,
        BOX_HI,
    )
    np.testing.assert_allclose(pc, [0.70, 0.22, 0.02], atol=1e-7)
    # Eq. 3.3 exactly when nothing clips
    vel, acc = jnp.array([0.1, -0.05, 0.02]), jnp.array([0.2, 0.1, -0.3])
    pc = dyn.position_command(pos, vel, acc, 0.2, 0.2, BOX_LO, BOX_HI)
    np.testing.assert_allclose(pc, pos + vel * 0.2 + 0.5 * acc * 0.04, atol=1e-7)


def test_torque_limits_hold():
    jac = jnp.eye(6)
    w = jnp.array([500.0, -500.0, 10.0, 100.0, -100.0, 1.0])
    lim = jnp.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
    np.testing.assert_allclose(dyn.joint_torque(jac, w, lim), [150, -150, 10, 28, -28, 1])


def test_ik_reaches_50_workspace_targets_from_home():
    rng = np.random.default_rng(3)
    q0 = jnp.asarray(Q_HOME, jnp.float32)
    _, r_grasp = kinematics.tcp_pose(q0)
    targets = jnp.asarray(
        rng.uniform([0.30, -0.22, 0.02], [0.70, 0.22, 0.47], size=(50, 3)), jnp.float32
    )
    solve = jax.jit(jax.vmap(lambda t: dyn.ik_dls(kinematics.tcp_kinematics, q0, t, r_grasp, 30)))
    qs = solve(targets)
    p, r, _ = jax.vmap(kinematics.tcp_kinematics)(qs)
    pos_err = np.linalg.norm(np.asarray(p - targets), axis=1)
    rot_err = np.linalg.norm(
        np.asarray(jax.vmap(kinematics.orientation_error, (0, None))(r, r_grasp)), axis=1
    )
    assert pos_err.max() < 1e-3, pos_err.max()
    assert rot_err.max() < 1e-3, rot_err.max()


def _public_calls():
    """(name, fn, example args) for every public function of the law."""
    mass, jac, bias, grav, jdq, xdot, err, action = _inputs(4)
    ts = dyn.task_space(jac, mass, bias, grav, jdq)
    imp = dyn.impedance("vic", action, P)
    q0 = jnp.asarray(Q_HOME, jnp.float32)
    _, r0 = kinematics.tcp_pose(q0)
    lim = jnp.full(6, 100.0)
    pos = jnp.array([0.5, 0.0, 0.2])
    return [
        ("damped_inverse_transpose", lambda j: dyn.damped_inverse_transpose(j, 1e-3), (jac,)),
        ("task_space", dyn.task_space, (jac, mass, bias, grav, jdq)),
        ("action_to_stiffness", lambda a: dyn.action_to_stiffness(a, -10.0, 10.0), (action,)),
        ("impedance", lambda a: dyn.impedance("vic", a, P), (action,)),
        (
            "control_wrench",
            lambda e, v, t, i: dyn.control_wrench("vic", e, v, t, i),
            (err, xdot, ts, imp),
        ),
        ("weight_wrench", lambda m: dyn.weight_wrench("lift", m), (jnp.float32(2.0),)),
        (
            "admittance_accel",
            lambda w, e, v: dyn.admittance_accel(w, e, v, jnp.ones(6), P),
            (err, err, xdot),
        ),
        (
            "position_command",
            lambda p, v, a: dyn.position_command(p, v, a, 0.2, 0.2, BOX_LO, BOX_HI),
            (pos, xdot[:3], err[:3]),
        ),
        ("ik_dls", lambda t: dyn.ik_dls(kinematics.tcp_kinematics, q0, t, r0, 5), (pos,)),
        ("joint_torque", lambda j, w: dyn.joint_torque(j, w, lim), (jac, err)),
        (
            "admittance_position",
            lambda a, e, v, t, p, m: dyn.admittance_position(
                "vic", "lift", a, e, v, t, p, m, 0.2, BOX_LO, BOX_HI, P
            ),
            (action, err, xdot, ts, pos, jnp.float32(2.0)),
        ),
        (
            "torque_command",
            lambda a, e, v, t, j: dyn.torque_command("vic", a, e, v, t, j, lim, P),
            (action, err, xdot, ts, jac),
        ),
    ]


def _batch(args, n, seed):
    rng = np.random.default_rng(seed)
    return jax.tree.map(
        lambda x: (
            jnp.asarray(x)[None]
            + 0.01 * jnp.asarray(rng.normal(size=(n,) + jnp.shape(x)), jnp.asarray(x).dtype)
        ),
        args,
    )


@pytest.mark.parametrize(
    "name, fn, args", _public_calls(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_jits_once_and_vmap_equals_loop(name, fn, args):
    traces = []

    def counted(*a):
        traces.append(1)
        return fn(*a)

    jitted = jax.jit(counted)
    batch = _batch(args, 8, seed=len(name))
    for i in range(3):
        jax.block_until_ready(jitted(*jax.tree.map(lambda x, i=i: x[i], batch)))
    assert len(traces) == 1, f"{name} traced {len(traces)} times"
    vmapped = jax.jit(jax.vmap(fn))(*batch)
    looped = [fn(*jax.tree.map(lambda x, i=i: x[i], batch)) for i in range(8)]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *looped)
    jax.tree.map(
        lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5), vmapped, stacked
    )


def test_unknown_controller_refused():
    with pytest.raises(ValueError, match="controller must be one of"):
        dyn.impedance("pid", jnp.zeros(3), P)


def test_stiffness_to_action_inverts_action_to_stiffness():
    """The searched baselines work in N/m and act through actions: the inverse map must give
    back the action (and the ends of the range its ends). Catches the inverse without its
    factor 2 or with the range's ends swapped (a searched K acted as another K)."""
    a = np.linspace(-1.0, 1.0, 21)
    for lo, hi in ((0.0, 1800.0), (-1200.0, 1200.0), (-12.0, 12.0)):
        k = np.asarray(dyn.action_to_stiffness(a, lo, hi), np.float64)
        np.testing.assert_allclose(dyn.stiffness_to_action(k, lo, hi), a, atol=1e-6)
        assert (
            dyn.stiffness_to_action(lo, lo, hi) == -1.0
            and dyn.stiffness_to_action(hi, lo, hi) == 1.0
        )
