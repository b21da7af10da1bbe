"""The thesis-code law of SPEC 2b (`dynamics.thesis_code_*`) against the thesis's listings.

The reference below is a plain NumPy transcription of the arithmetic of the appendix listings
(L2 reaching / L3 lifting env, L4 / L5 their PD versions, L6 the fixed-impedance driver),
written from the listings and not from vicjax: 6-vectors, diagonal matrices, positions in cm,
the 0.01 factor without 1/2, the per-phase sign of K_a, the step clip and the box. Everything
runs in float64 inside `jax.enable_x64(True)` so that 1e-9 is a meaningful tolerance; the
context manager keeps x64 from leaking into other test modules.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import dynamics as dyn

# ---- the listings' numbers, read off again here (not taken from ThesisCodeParams) -------------
# (K action bound vic, K action bound pd, eps, t, step clip, box low, box high): L3/L5 (lift) and
# L2/L4 (approach); the box z bounds are absolute, in the code's robot frame.
CODE = {
    "lift": dict(
        k_vic=12.0, k_pd=60.0, eps=10.0, t=0.2, clip=0.2,
        lo=[0.29, -0.22, 0.22], hi=[0.60, 0.22, 0.50],
    ),
    "approach": dict(
        k_vic=6.0, k_pd=6.0, eps=0.75, t=0.5, clip=0.5,
        lo=[0.29, -0.22, 0.20], hi=[0.60, 0.22, 0.40],
    ),
}  # fmt: skip
CODE_GRASP_Z = 0.215  # the flange height of the code's grasp (L3:215)
K_FIXED = 4.8  # L6:31
K_ROT = 1000.0  # L2:253, L3:290
G = 9.81  # L3:87


def code_command_np(
    controller, phase, a, goal, pos, mu_xdot, gamma, jac, qdot, mass, grasp_z,
    *, half=False, units=100.0, lift_sign_as_approach=False,
):  # fmt: skip
    """One `step` of the listings' env, from the action to the commanded flange position (m).

    half, units and lift_sign_as_approach turn on the bugs the property tests guard against:
    the 1/2 of Eq. 3.3, positions in metres instead of cm, the approach's K_a sign in the lift.
    """
    c = CODE[phase]
    if controller == "fixed":
        k = np.full(3, K_FIXED)
    elif controller == "vic":
        k = c["k_vic"] * np.asarray(a)  # the policy's range * tanh output
    else:
        k = c["k_pd"] * np.asarray(a)
    ki = np.diag(np.append(k, [K_ROT, K_ROT, K_ROT]))
    di = c["eps"] * ki
    ka = 1.0 * np.identity(6)
    da = c["eps"] * ka
    md = 3.0 * np.identity(6)
    x_m = units * np.array([pos[0], pos[1], pos[2], 0, 0, 0])
    x_d = units * np.array([goal[0], goal[1], goal[2], 0, 0, 0])
    xdot_m = jac @ qdot
    xdm = x_d - x_m
    if controller == "pd":
        w_e = ki @ xdm - di @ xdot_m
    else:
        w_e = mu_xdot + gamma + ki @ xdm - di @ xdot_m
    if phase == "lift":
        xa = -xdm if lift_sign_as_approach else xdm
        a_term = ka @ xa + da @ xdot_m
        b = w_e - mass * np.array([0, 0, G, 0, 0, 0]) - a_term
    else:
        a_term = ka @ (-xdm) + da @ xdot_m
        b = w_e - a_term
    xddot = np.linalg.inv(md) @ b
    x_c = xdot_m * c["t"] + (0.5 if half else 1.0) * xddot * c["t"] ** 2
    x_c = 0.01 * x_c
    x_c = np.clip(x_c, -c["clip"], c["clip"])
    x_c[:3] += pos
    shift = grasp_z - CODE_GRASP_Z
    lo = np.array(c["lo"] + [0, 0, 0]) + np.array([0, 0, shift, 0, 0, 0])
    hi = np.array(c["hi"] + [0, 0, 0]) + np.array([0, 0, shift, 0, 0, 0])
    return np.clip(x_c, lo, hi)[:3]


def _ts(lam, mu_xdot, gamma, jinv_t=None):
    jinv_t = jnp.eye(6) if jinv_t is None else jinv_t
    return dyn.TaskSpace(jinv_t=jinv_t, lam=lam, mu_xdot=mu_xdot, gamma=gamma)


def _samples(rng, n, phase):
    """Random arm states, positions and goals inside the code's workspace, actions, masses."""
    c = CODE[phase]
    grasp_z = rng.uniform(0.1, 0.3, n)
    shift = grasp_z - CODE_GRASP_Z
    lo, hi = np.array(c["lo"]), np.array(c["hi"])

    def inside():
        p = rng.uniform(lo, hi, (n, 3))
        p[:, 2] += shift
        return p

    a = rng.normal(size=(n, 6, 6))
    return dict(
        a=rng.uniform(-1, 1, (n, 3)),
        goal=inside(),
        pos=inside(),
        lam=a @ np.swapaxes(a, 1, 2) + 2 * np.eye(6),
        mu_xdot=rng.normal(0, 3, (n, 6)),
        gamma=rng.normal(0, 20, (n, 6)) + np.array([0, 0, 45, 0, 0, 0]),
        jac=rng.normal(size=(n, 6, 6)) + 3 * np.eye(6),
        qdot=rng.normal(0, 0.3, (n, 6)),
        rot_err=rng.normal(0, 0.1, (n, 3)),
        mass=rng.uniform(1, 4, n),
        grasp_z=grasp_z,
    )


def _jax_command(phase):
    """jit(vmap) of the whole law over samples, the controller a traced index."""
    p = dyn.thesis_code_params(phase)

    def one(ctrl, a, goal, pos, lam, mu_xdot, gamma, jac, qdot, rot_err, mass, grasp_z):
        err = jnp.concatenate([goal - pos, rot_err])
        xdot = jac @ qdot
        ts = _ts(lam, mu_xdot, gamma)
        return dyn.thesis_code_command(ctrl, phase, a, err, xdot, ts, pos, mass, grasp_z, p)

    return jax.jit(jax.vmap(one, in_axes=(None,) + (0,) * 11))


KEYS = ("a", "goal", "pos", "lam", "mu_xdot", "gamma", "jac", "qdot", "rot_err", "mass", "grasp_z")
NP_KEYS = ("a", "goal", "pos", "mu_xdot", "gamma", "jac", "qdot", "mass", "grasp_z")


def _np_one(ctrl, phase, s, i=0, **bugs):
    """The reference on sample i of `_samples` (the code's orientation error is 0)."""
    return code_command_np(ctrl, phase, *(s[k][i] for k in NP_KEYS), **bugs)


def _jax_one(ctrl, phase, s, i=0):
    """The JAX law on sample i, with a zero orientation error."""
    err = jnp.concatenate([jnp.asarray(s["goal"][i] - s["pos"][i]), jnp.zeros(3)])
    ts = _ts(s["lam"][i], s["mu_xdot"][i], s["gamma"][i])
    xdot = jnp.asarray(s["jac"][i] @ s["qdot"][i])
    p = dyn.thesis_code_params(phase)
    return dyn.thesis_code_command(
        ctrl, phase, s["a"][i], err, xdot, ts, s["pos"][i], s["mass"][i], s["grasp_z"][i], p
    )


@pytest.mark.parametrize("phase", ["lift", "approach"])
def test_matches_numpy_transcription_of_the_listings(phase):
    """Random states, all three controllers (one compiled program, the controller a traced
    index), masses 1-4 kg: the JAX law equals the listings' arithmetic to 1e-9 m. Catches any
    unit, sign, factor, clip or box slip, swapped controller indices, and rotational rows leaking
    into the position (the reference has a zero orientation error, the JAX law a random one)."""
    n = 64
    rng = np.random.default_rng(7 if phase == "lift" else 8)
    s = _samples(rng, n, phase)
    with jax.enable_x64(True):
        fn = _jax_command(phase)
        for idx, ctrl in enumerate(dyn.CONTROLLERS):
            got = np.asarray(fn(jnp.int32(idx), *(jnp.asarray(s[k]) for k in KEYS)))
            assert got.dtype == np.float64
            want = np.stack([_np_one(ctrl, phase, s, i) for i in range(n)])
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=ctrl)
            # not a vacuous match: most commands are strictly inside the box, not on a bound
            shift = np.zeros((n, 3))
            shift[:, 2] = s["grasp_z"] - CODE_GRASP_Z
            lo, hi = np.array(CODE[phase]["lo"]) + shift, np.array(CODE[phase]["hi"]) + shift
            inside = (got > lo + 1e-9) & (got < hi - 1e-9)
            assert inside.mean() > 0.5, (ctrl, inside.mean())
            # and the name, unjitted and with no orientation error, gives what the index gives
            np.testing.assert_allclose(_jax_one(ctrl, phase, s, 0), got[0], rtol=0, atol=1e-12)


def test_params_are_the_listings_constants():
    """Per-phase defaults equal the numbers read off the listings (this file's CODE table).
    Catches a default taken from the thesis text instead (eps 10 in approach, K_rot 50, K in N/m,
    the PD lift's +-60 used for the PD approach) or an absolute/relative box mix-up."""
    for phase, c in CODE.items():
        p = dyn.thesis_code_params(phase)
        assert (p.k_high, p.k_pd_high, p.eps, p.t, p.step_clip) == pytest.approx(
            (c["k_vic"], c["k_pd"], c["eps"], c["t"], c["clip"])
        )
        assert (p.k_fixed, p.k_rot, p.k_a, p.m_d, p.step_scale, p.gravity) == pytest.approx(
            (K_FIXED, K_ROT, 1.0, 3.0, 0.01, G)
        )
        with jax.enable_x64(True):
            lo, hi = dyn.thesis_code_box(CODE_GRASP_Z, p)
        np.testing.assert_allclose(lo, c["lo"], atol=1e-12)
        np.testing.assert_allclose(hi, c["hi"], atol=1e-12)
        assert p.k_a_sign == (-1.0 if phase == "lift" else 1.0)
    lift = dyn.thesis_code_params("lift")
    assert (lift.box_z_low, lift.box_z_high) == pytest.approx((0.005, 0.285))
    with pytest.raises(ValueError):
        dyn.thesis_code_params("place")


# ---- property tests: each pins one fact of the code's law, independently of the reference ----
def _pd_command(phase, err, xdot, k_axis=1.0, p=None, pos=(0.45, 0.0, 0.35), grasp_z=0.215):
    """pd (no model terms) with a = k_axis on every axis, mass 2 kg."""
    p = dyn.thesis_code_params(phase) if p is None else p
    z6 = jnp.zeros(6)
    ts = _ts(jnp.eye(6), z6, z6)
    a = jnp.full(3, k_axis)
    return dyn.thesis_code_command(
        "pd", phase, a, jnp.asarray(err), jnp.asarray(xdot), ts, jnp.asarray(pos), 2.0,
        grasp_z, p,
    )  # fmt: skip


@pytest.mark.parametrize("phase", ["lift", "approach"])
def test_lift_subtracts_the_ka_spring_and_approach_adds_it(phase):
    """Bug caught: the K_a sign of the lift (the code subtracts K_a (x_d - x_m), L3:329-331) or
    of the approach (adds it, L2:286-287) written the other way, e.g. Eq. 3.2's sign in the lift.
    Raising K_a by 1 moves the command by -/+ 0.01 t^2 e_cm / M_d; flipping the sign parameter
    changes the command; the reference with the approach's sign in the lift differs."""
    with jax.enable_x64(True):
        p = dyn.thesis_code_params(phase)
        err = jnp.array([0.02, -0.01, 0.03, 0, 0, 0])  # m
        base = _pd_command(phase, err, jnp.zeros(6), p=p)
        more = _pd_command(phase, err, jnp.zeros(6), p=p._replace(k_a=2.0))
        sign = -1.0 if phase == "lift" else 1.0
        want = sign * 0.01 * p.t**2 * (100.0 * err[:3]) / 3.0
        np.testing.assert_allclose(more - base, want, rtol=1e-12, atol=1e-15)
        flipped = _pd_command(phase, err, jnp.zeros(6), p=p._replace(k_a_sign=-p.k_a_sign))
        assert np.max(np.abs(flipped - base)) > 1e-4
    if phase == "lift":
        s = _samples(np.random.default_rng(3), 1, "lift")
        wrong = _np_one("vic", "lift", s, lift_sign_as_approach=True)
        assert np.max(np.abs(_np_one("vic", "lift", s) - wrong)) > 1e-4


@pytest.mark.parametrize("phase", ["lift", "approach"])
def test_step_has_no_half_and_scales_velocity_by_001(phase):
    """Bug caught: the 1/2 of Eq. 3.3 put back (the code's step is 0.01 (xdot t + xddot t^2),
    L3:335-336), or the 0.01 applied to the acceleration term only (it scales xdot t as well)."""
    with jax.enable_x64(True):
        p = dyn.thesis_code_params(phase)
        pos = jnp.array([0.45, 0.0, 0.215 + 0.1])
        acc = jnp.array([7.0, -5.0, 11.0])
        got = dyn.thesis_code_step(pos, jnp.zeros(3), acc, 0.215, p) - pos
        np.testing.assert_allclose(got, 0.01 * acc * p.t**2, rtol=1e-12)
        assert np.max(np.abs(got - 0.005 * acc * p.t**2)) > 1e-4
        vel = jnp.array([0.3, -0.2, 0.1])
        got = dyn.thesis_code_step(pos, vel, jnp.zeros(3), 0.215, p) - pos
        np.testing.assert_allclose(got, 0.01 * vel * p.t, rtol=1e-12)
    s = _samples(np.random.default_rng(4), 1, phase)
    with jax.enable_x64(True):
        got = np.asarray(_jax_one("vic", phase, s))
    np.testing.assert_allclose(got, _np_one("vic", phase, s), rtol=0, atol=1e-9)
    assert np.max(np.abs(got - _np_one("vic", phase, s, half=True))) > 1e-4


@pytest.mark.parametrize("phase", ["lift", "approach"])
def test_positions_in_cm_velocities_in_m_per_s(phase):
    """Bug caught: the error left in metres (K per cm then acts on metres: a 100x weaker spring),
    or xdot scaled to cm/s with it (the code keeps xdot = J qdot in m/s, L3:308). A 1 cm error
    with K = k_pd_high (a = 1) gives delta = 0.01 t^2 (K + s K_a) / M_d; 1 cm/s gives
    0.01 (v t - t^2 eps (K + K_a) v / M_d)."""
    with jax.enable_x64(True):
        p = dyn.thesis_code_params(phase)
        s = p.k_a_sign
        pos = jnp.array([0.45, 0.0, 0.35])
        got = _pd_command(phase, jnp.array([0.01, 0, 0, 0, 0, 0]), jnp.zeros(6), p=p) - pos
        k = p.k_pd_high
        want_x = 0.01 * p.t**2 * (k * 1.0 + s * 1.0 * 1.0) / 3.0  # e = 1 cm
        # the lift's z row carries the 2 kg weight: -0.01 t^2 m g / M_d
        want_z = -0.01 * p.t**2 * 2.0 * 9.81 / 3.0 if phase == "lift" else 0.0
        np.testing.assert_allclose(got, [want_x, 0, want_z], rtol=1e-12, atol=1e-15)
        metres = 0.01 * p.t**2 * (k + s) * 0.01 / 3.0
        assert abs(got[0] - metres) > 0.5 * abs(want_x)
        v = 0.01  # m/s
        got = _pd_command(phase, jnp.zeros(6), jnp.array([v, 0, 0, 0, 0, 0]), p=p) - pos
        want_x = 0.01 * (v * p.t - p.t**2 * p.eps * (k + 1.0) * v / 3.0)
        np.testing.assert_allclose(got, [want_x, 0, want_z], rtol=1e-12, atol=1e-15)
    smp = _samples(np.random.default_rng(5), 1, phase)
    with jax.enable_x64(True):
        got = np.asarray(_jax_one("pd", phase, smp))
    np.testing.assert_allclose(got, _np_one("pd", phase, smp), rtol=0, atol=1e-9)
    assert np.max(np.abs(got - _np_one("pd", phase, smp, units=1.0))) > 1e-4


def test_step_clip_binds_for_a_large_acceleration():
    """Bug caught: no per-axis step clip, the clip applied after adding the position (then it
    would pin the command near 0.2 m), or the other phase's bound (lift 0.2 m L3:337, approach
    0.5 m L2:293). The positions are chosen so the box does not bind."""
    with jax.enable_x64(True):
        lift = dyn.thesis_code_params("lift")
        gz = 0.215
        pos = jnp.array([0.30, 0.20, gz + 0.005])
        acc = jnp.array([1e4, -1e4, 1e4])  # 0.01 * 1e4 * 0.04 = 4 m unclipped
        got = dyn.thesis_code_step(pos, jnp.zeros(3), acc, gz, lift)
        np.testing.assert_allclose(got, pos + jnp.array([0.2, -0.2, 0.2]), atol=1e-12)
        # approach: the box is narrower than 0.5 m, so the clip shows only from outside it
        appr = dyn.thesis_code_params("approach")
        pos = jnp.array([0.05, 0.0, gz + 0.0])
        got = dyn.thesis_code_step(pos, jnp.zeros(3), jnp.array([1e4, 0, 0]), gz, appr)
        np.testing.assert_allclose(got, [0.55, 0.0, gz], atol=1e-12)


def test_box_clip_lift_relative_to_grasp_and_xy_absolute():
    """Bug caught: no box clip, the lift's z bounds taken absolute instead of 5 mm and 285 mm
    above the grasp (L3:62-63 against L3:215), or the SI workspace box (x up to 0.70) used in
    place of the code's x in [0.29, 0.60], y in [-0.22, 0.22]. The accelerations saturate the
    0.2 m step clip, which carries the command past the box from near its faces."""
    big = jnp.array([1e3, 1e3, 1e3])
    zero = jnp.zeros(3)
    with jax.enable_x64(True):
        lift = dyn.thesis_code_params("lift")
        for gz in (0.215, 0.05):
            up = dyn.thesis_code_step(jnp.array([0.55, 0.15, gz + 0.2]), zero, big, gz, lift)
            np.testing.assert_allclose(up, [0.60, 0.22, gz + 0.285], atol=1e-12)
            down = dyn.thesis_code_step(jnp.array([0.35, -0.15, gz + 0.1]), zero, -big, gz, lift)
            np.testing.assert_allclose(down, [0.29, -0.22, gz + 0.005], atol=1e-12)
            far = dyn.thesis_code_step(jnp.array([0.8, -0.5, gz + 0.6]), zero, zero, gz, lift)
            np.testing.assert_allclose(far, [0.60, -0.22, gz + 0.285], atol=1e-12)
            inside = jnp.array([0.45, 0.0, gz + 0.1])
            np.testing.assert_allclose(
                dyn.thesis_code_step(inside, zero, zero, gz, lift), inside, atol=1e-15
            )
        appr = dyn.thesis_code_params("approach")
        low = dyn.thesis_code_step(jnp.array([0.45, 0.0, 0.0]), zero, zero, 0.215, appr)
        np.testing.assert_allclose(low, [0.45, 0.0, 0.20], atol=1e-12)
        high = dyn.thesis_code_step(jnp.array([0.45, 0.0, 0.3]), zero, big, 0.215, appr)
        np.testing.assert_allclose(high, [0.60, 0.22, 0.40], atol=1e-12)


def test_settled_lift_error_recursion_and_fixed_point():
    """SPEC 2b's settled-arm recursion, derived from the law (lift, vic, xdot = 0, mu xdot = 0):

    b = gamma + K e - m g e_z - K_a e   (e = x_d - x_m in cm, K per cm, K_a = 1)
    delta_p [m] = 0.01 t^2 b / M_d = 0.01 * 0.04 / 3 = 1.333e-4 m per N of b
    e [cm] <- e - 100 delta_p = e - 0.01333 ((K - 1) e + gamma - m g e_z)
    (in metres: e <- e - 1.333e-4 ((100 K - 100) e + gamma - m g e_z), K still per cm)

    so e* = (m g e_z - gamma) / (K - 1) cm, reached for 1 < K < 151 (factor 1 - 0.01333 (K-1))
    and repelling for K < 1. A point-mass arm (position <- command, xdot = 0) iterated with the
    law must follow the recursion exactly and settle at e*. Bugs caught: the K_a sign (it would
    give K + 1), cm/m slips (factor 0.0133 vs 1.33e-4 or 1.33), a 1/2 in the step (0.00667)."""
    coef = 100.0 * 0.01 * 0.2**2 / 3.0
    assert coef == pytest.approx(0.013333333333, rel=1e-9)
    with jax.enable_x64(True):
        p = dyn.thesis_code_params("lift")
        gz = 0.215
        goal = jnp.array([0.45, 0.11, gz + 0.22])  # the code's lift goal (L3:130-132)
        gamma = jnp.array([3.0, -2.0, 45.0, 0.4, -0.3, 0.2])  # N; gamma_z in the +41-54 N band
        ts = _ts(jnp.eye(6), jnp.zeros(6), gamma)
        a = jnp.array([0.5, 0.75, 1.0])  # K = 6, 9, 12 per cm
        k = 12.0 * a

        def law(pos, mass):
            err = jnp.concatenate([goal - pos, jnp.zeros(3)])
            return dyn.thesis_code_command("vic", "lift", a, err, jnp.zeros(6), ts, pos, mass, gz,
                                           p)  # fmt: skip

        @jax.jit
        def settle(mass):
            pos0 = jnp.array([0.40, 0.05, gz + 0.005])
            return jax.lax.fori_loop(0, 1500, lambda i, x: law(x, mass), pos0)

        for mass in (1.0, 2.5, 4.0):
            w = np.array([0.0, 0.0, mass * 9.81])
            # one step follows the recursion exactly
            pos = jnp.array([0.40, 0.05, gz + 0.005])
            e0 = 100.0 * np.asarray(goal - pos)
            e1 = 100.0 * np.asarray(goal - law(pos, mass))
            np.testing.assert_allclose(
                e1, e0 - coef * ((k - 1.0) * e0 + gamma[:3] - w), rtol=1e-12, atol=1e-12
            )
            e_star = (w - np.asarray(gamma[:3])) / (k - 1.0)  # cm
            e_end = 100.0 * np.asarray(goal - settle(mass))
            np.testing.assert_allclose(e_end, e_star, rtol=0, atol=1e-9)
        # K < 1: the fixed point repels, by the factor 1 - coef (K - 1) > 1
        a_neg = jnp.array([-0.5, -0.5, -0.5])  # K = -6 per cm
        mass = 2.0
        e_star = (np.array([0, 0, mass * 9.81]) - np.asarray(gamma[:3])) / (-6.0 - 1.0)
        pos = goal - (e_star + 0.5) / 100.0
        err = jnp.concatenate([goal - pos, jnp.zeros(3)])
        nxt = dyn.thesis_code_command("vic", "lift", a_neg, err, jnp.zeros(6), ts, pos, mass, gz, p)
        dev = 100.0 * np.asarray(goal - nxt) - e_star
        np.testing.assert_allclose(dev, 0.5 * (1.0 - coef * (-7.0)), rtol=1e-9)
