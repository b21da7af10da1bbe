"""The thesis code's law (SPEC 2b) in the environment: `env.law = "thesis_code"`, the settle
after each move, and the gravity-compensated servo, measured on a CPU with two environments
(1 kg and 4 kg) in the code's lift timing, on the C MuJoCo engine (a physics fact needs no MJX; the
engines agree by tests/test_engines.py).

Timing: the code published a joint trajectory lasting t = 0.2 s and slept 0.5 s from the same
moment before it read the next state (its listing, L3:357-362), so its period was 0.5 s: here
control_dt = 0.2 s of move and settle_dt = 0.3 s of hold. The settle is needed for what is
measured: the servos' slow pole is about 65 ms (kp 4000, kv 300), and SPEC 2b's resting error
is the fixed point of a settled arm (xdot ~ 0 at the reading). Each step is 250 physics steps,
about 1 s of CPU for the pair.

Programs (compiled once, shared by every test through functools.cache): one reset and one
grasp_at (the plain environment's; the gravcomp model differs only in values, so its states
are the same pytree), one probe (the law's command from the state, computed here from
`dynamics` and `robot` and not through the env), and one transition per servo, plain and
gravcomp: two step programs, since test (d) compares the servos.
"""

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import arm_model, kinematics
from vicjax import config as vcfg
from vicjax import dynamics as dyn
from vicjax import env as E

pytestmark = pytest.mark.xdist_group("thesis_code_env")  # one worker compiles these programs

N = 2
MASSES = (1.0, 4.0)  # kg, env 0 and env 1
MOVE = 0.2  # s, the code's lift t (L3:86)
SETTLE = 0.3  # s, the rest of the code's 0.5 s sleep
G = 9.81


@functools.cache
def _env(servo):
    cfg = E.EnvConfig(
        phase="lift", law="thesis_code", servo=servo, obs="thesis", num_envs=N,
        control_dt=MOVE, settle_dt=SETTLE, engine="mujoco",
    )  # fmt: skip
    env = E.UR5Env.create(cfg)
    return env, jax.jit(env.transition)


@functools.cache
def _programs():
    """(reset, grasp_at, probe) of the plain environment, shared by both servos."""
    env, _ = _env("plain")
    return jax.jit(env.reset), jax.jit(env.grasp_at), jax.jit(jax.vmap(_probe_one, (0, 0, None, 0)))


def _probe_one(st, action, p, grasp_z):
    """The law's terms at one environment's state, built from the arm model and dynamics (not
    from the env's own wiring): (p_c, TCP position, gamma_z, zdot). grasp_z is passed by the
    test."""
    env, _ = _env("plain")
    r = env.robot
    arm = arm_model.arm_state(st.data.qpos[r.arm_qpos], st.data.qvel[r.arm_dof])
    r_grasp = kinematics.tcp_pose(jnp.asarray(kinematics.Q_HOME, arm.q.dtype))[1]
    err = jnp.concatenate([st.goal - arm.pos, kinematics.orientation_error(arm.rot, r_grasp)])
    xdot = arm.jac @ arm.qdot
    ts = dyn.task_space(arm.jac, arm.mass, arm.bias, arm.grav, arm.jdot_qdot)
    code = p.code._replace(t=MOVE)  # the move time is the code's t
    p_c = dyn.thesis_code_command(
        p.controller, "lift", action, err, xdot, ts, arm.pos, st.mass, grasp_z, code
    )
    return p_c, arm.pos, ts.gamma[2], xdot[2]


def _params(controller="vic", k=12.0, payload=0.0, t=MOVE):
    """EnvParams as Config.hyper() builds them: one K bound for vic and pd (per cm)."""
    k = float(k)
    code = dyn.thesis_code_params("lift")._replace(k_high=k, k_pd_high=k, t=float(t))
    return E.EnvParams(
        code=code, payload_comp=float(payload), end_on_success=False,
        controller=dyn.CONTROLLERS.index(controller),
    )  # fmt: skip


def _actions(*rows):
    return jnp.asarray(rows if len(rows) == N else rows * N, jnp.float32)


def _start(at_goal):
    """Two lift episodes, 1 kg and 4 kg, the cube grasped on the table (or, at_goal, moved
    with the arm to the lift goal at rest); and the grasp height the code's box is relative
    to (the cube's height on the table, read here from the cube, not from env.grasp_z)."""
    reset, grasp_at, _ = _programs()
    env, _ = _env("plain")
    s = reset(jax.random.PRNGKey(0), _params())
    s = s._replace(mass=jnp.asarray(MASSES, s.mass.dtype))
    grasp_z = s.data.qpos[:, env.robot.cube_qpos[2]]
    if at_goal:
        s = grasp_at(s, s.goal)._replace(grasp_z=s.grasp_z)  # the episode's grasp stays
    return s, grasp_z


class Step:
    """What one control step did: the command issued from the state before it, where the
    TCP and cube are after it, and the law's gamma_z and zdot there."""

    def __init__(self, p_c, pos0, pos, gamma_z, zdot, slip, dropped):
        self.p_c, self.pos0, self.pos, self.gamma_z, self.zdot = p_c, pos0, pos, gamma_z, zdot
        self.slip, self.dropped = slip, dropped

    @property
    def sag(self):
        """m: how far below its command the TCP rests (the servo's steady-state shortfall)."""
        return self.p_c[:, 2] - self.pos[:, 2]


@functools.cache
def _rollout(servo, controller, act, k, payload, at_goal, steps):
    env, transition = _env(servo)
    _, _, probe = _programs()
    p = _params(controller, k, payload)
    a = _actions((act, act, act))
    s, grasp_z = _start(at_goal)
    out = []
    p_c, pos0, _, _ = probe(s, a, p, grasp_z)
    for _ in range(steps):
        s = transition(s, a, p)
        nxt, pos, gamma_z, zdot = probe(s, a, p, grasp_z)
        cube = s.data.qpos[:, env.robot.cube_qpos[:3]]
        slip = np.linalg.norm(np.asarray(cube - pos), axis=1)
        out.append(Step(*map(np.asarray, (p_c, pos0, pos, gamma_z, zdot)), slip,
                        np.asarray(s.metrics.dropped)))  # fmt: skip
        p_c, pos0 = nxt, pos
    return s, out


def _resting(servo, payload):
    """The settled lift at a constant K = 36 per cm (vic, a = 1), started at rest at the
    goal: 12 steps. K = 36 instead of the code's 12 only makes the error map contract faster
    (e <- e - (t^2/M_d)(K - 1) e: 0.53 per step instead of 0.85), the fixed point is the same
    formula."""
    return _rollout(servo, "vic", 1.0, 36.0, payload, True, 12)


def test_env_command_is_the_code_law_on_the_env_state():
    """(a) The executed joint target (the servo ctrl after a step, payload feedforward off) is
    the IK of dynamics.thesis_code_command on the env's own state: env 0 pushes down (a = -1,
    the box's z floor, grasp + 5 mm, binds), env 1 lifts (a = +1, the K_a spring's sign and the
    cm scale matter: a flipped sign moves the command 5.9 mm, metres instead of cm 100x). The
    params carry a wrong t (0.5 s): the law must use the move time env.control_dt. Catches cm/m
    slips, a wrong grasp_z (the box from the goal or from z = 0), the approach's K_a sign in the
    lift, t read from the params, the mass not reaching m_o g, and a phase mix-up."""
    env, transition = _env("plain")
    _, _, probe = _programs()
    s, grasp_z = _start(at_goal=False)
    np.testing.assert_allclose(s.grasp_z, grasp_z, atol=1e-6)  # the state carries the grasp
    a = _actions((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    want, pos, _, _ = probe(s, a, _params(), grasp_z)
    got = transition(s, a, _params(t=0.5))
    q_c = got.data.ctrl[:, env.robot.arm_act]
    p_got = jax.vmap(lambda q: kinematics.tcp_pose(q)[0])(q_c)
    # IK residual: 8 DLS iterations from the measured q leave < 0.1 mm (0.02 of the sign bug)
    np.testing.assert_allclose(p_got, want, atol=1e-4)
    np.testing.assert_allclose(want[0, 2], grasp_z[0] + 0.005, atol=1e-6)  # the box's floor
    assert np.all(want[1, 2] - pos[1, 2] > 0.02)  # the lift commands a real step up


@pytest.mark.parametrize("controller, k", [("vic", 12.0), ("pd", 60.0)])
def test_constant_actions_stay_inside_the_step_clip_and_hold_the_cube(controller, k):
    """(b) SPEC 2b: under the code's law, with constant actions at the top of the code's
    ranges (vic K = 12 per cm; pd K = 60 per cm, its lift's range), the command never reaches
    the 0.2 m step clip and the cube stays in the grip, 1 kg and 4 kg, for 6 steps from the
    table (measured: first steps 3.3-3.7 cm for vic, 16.8-17.2 cm for pd, 86% of the clip).
    Catches K taken in N/m or a lost 0.01 (steps 100x: the clip binds), a step that does not
    lift, and a move that shakes the cube loose."""
    _, steps = _rollout("plain", controller, 1.0, k, 0.0, False, 6)
    clip = dyn.thesis_code_params("lift").step_clip
    moves = np.stack([np.abs(st.p_c - st.pos0) for st in steps])  # (steps, N, 3)
    assert np.all(moves < clip - 1e-3), moves.max()
    assert moves[0, :, 2].min() > (0.1 if controller == "pd" else 0.02)  # a real lift
    assert not any(st.dropped.any() for st in steps)
    assert max(st.slip.max() for st in steps) < 0.01  # m: held within 1 cm (drop: 3 cm)
    assert np.all(steps[-1].pos[:, 2] > steps[0].pos0[:, 2] + 0.1)  # cube off the table


@pytest.mark.parametrize("servo, payload", [("gravcomp", 1.0), ("plain", 0.0)])
def test_resting_error_is_the_fixed_point_of_the_code_law(servo, payload):
    """(c) SPEC 2b: a settled arm's error follows e <- e - (t^2 / M_d)((K - 1) e + gamma_z - m g)
    per step (e in cm), so it rests at e* = (m g - gamma_z) / (K - 1). A servo that rests s
    metres below its command adds M_d s / (0.01 t^2) newtons, i.e. 300 s / t^2: measured e
    must equal (m g - gamma_z + 300 s / t^2) / (K - 1) with the measured s, for either servo
    (the fixed point, xdot ~ 0 after the settle). With the sag-free servo (gravcomp and the
    payload fed forward) s ~ 0 and e is the formula itself; the plain servo's 6-10 mm sag moves
    it by 1-2 cm. Tolerance 0.01 cm: the error still left after 12 steps (0.53^12 of 1.1 cm,
    < 1e-3 cm), the xdot terms ((D + D_a) zdot < 370 * 3e-4 m/s = 0.1 N, < 3e-3 cm) and the
    IK residual (< 1e-3 cm). Catches K_a with the wrong sign (K + 1), m_o g missing or doubled,
    gamma in the wrong frame or units, and a servo that has not settled at the reading."""
    s, steps = _resting(servo, payload)
    last = steps[-1]
    k = 36.0
    m = np.asarray(MASSES)
    e = 100.0 * (np.asarray(s.goal)[:, 2] - last.pos[:, 2])  # cm
    formula = (m * G - last.gamma_z) / (k - 1.0)
    with_sag = (m * G - last.gamma_z + 3.0 * last.sag / (0.01 * MOVE**2)) / (k - 1.0)
    assert np.all(np.abs(last.zdot) < 1e-3)  # settled: under 1 mm/s at the reading
    np.testing.assert_allclose(e, with_sag, atol=0.01)
    assert 40.0 < last.gamma_z.min() and last.gamma_z.max() < 60.0  # N, SPEC 2b: +41-54
    if payload:
        assert np.all(np.abs(last.sag) < 5e-5)  # m: sag-free
        np.testing.assert_allclose(e, formula, atol=0.01)
    else:
        assert np.all(last.sag > 5e-3)  # m: the plain servo sags 6-10 mm
        assert np.all(e - formula > 1.0)  # cm: which shifts the rest by over a centimetre
    assert not last.dropped.any()


def test_gravcomp_servo_sags_less_than_the_plain_one():
    """(d) At the lift goal with the law holding (3 settled steps), the plain servo sags under
    the arm's weight and the cube's, the gravcomp servo under the cube's only, and with the
    payload fed forward not at all. Catches gravcomp not reaching MJX (set on a compiled model:
    no effect), compensation applied twice or with the wrong sign (it would rise above its
    target), and a payload feedforward in the wrong direction."""
    sag = {
        "plain": _resting("plain", 0.0)[1][2].sag,  # the third step of test (c)'s rollouts
        "gravcomp": _rollout("gravcomp", "vic", 1.0, 36.0, 0.0, True, 3)[1][2].sag,
        "gravcomp+payload": _resting("gravcomp", 1.0)[1][2].sag,
    }
    heavy = {k: 1e3 * v[1] for k, v in sag.items()}  # mm, the 4 kg environment
    print("sag at the lift goal, 4 kg (mm):", {k: round(float(v), 3) for k, v in heavy.items()})
    assert heavy["plain"] > heavy["gravcomp"] + 3.0  # the arm's own weight: ~5 mm
    assert 0.0 < heavy["gravcomp"] < heavy["plain"]
    assert abs(heavy["gravcomp+payload"]) < 0.05
    assert np.all(sag["plain"] > sag["gravcomp"])  # 1 kg too


# ---- configuration: no MJX program -------------------------------------------------------------
ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.toml"
THESIS_CODE = ROOT / "experiments" / "thesis_code"
CODE = ['env.law="thesis_code"', "env.k_range=[-12.0, 12.0]", "env.k_fixed=4.8"]


@pytest.mark.parametrize(
    "override, match",
    [
        (['env.interface="torque"', *CODE], r"env\.law = 'thesis_code' needs env\.interface"),
        (['env.law="thesis_code"'], r"env\.k_range must be symmetric"),
        ([*CODE, "env.k_range=[-1200.0, 1200.0]"], r"env\.k_range is per cm"),
        ([*CODE, "env.k_fixed=480.0"], r"env\.k_fixed is per cm"),
        (['env.interface="torque"', "env.settle_dt=0.1"], r"env\.settle_dt = 0\.1 needs env\."),
        (['env.interface="torque"', 'env.servo="gravcomp"'], r"env\.servo = 'gravcomp' needs"),
        (['env.interface="torque"', "env.payload_comp=1.0"], r"env\.payload_comp \(1\)"),
        (["env.settle_dt=0.003"], r"env\.settle_dt .* whole number of physics steps"),
        (['env.servo="pid"'], r"env\.servo must be one of"),
        (['env.k_ad_sign="minus"'], r"env\.k_ad_sign must be one of"),
        ([*CODE, "env.k_range=[0.0, 60.0]"], r"env\.code_k_range = 'free' departs"),
        ([*CODE, 'env.code_k_range="free"', "env.k_range=[-60.0, 30.0]"], r"-high <= low < high"),
        ([*CODE, 'env.code_k_range="free"', "env.k_range=[5.0, 5.0]"], r"-high <= low < high"),
    ],
)
def test_bad_thesis_code_settings_name_the_field(override, match):
    """Catches the code's law paired with the torque interface (which has no admittance law to
    replace), N/m written where the code's law reads per cm, an asymmetric range the code's
    K = k a cannot express, and servo settings given to an arm without servos."""
    with pytest.raises(vcfg.ConfigError, match=match):
        vcfg.load(SMOKE, override)


def test_free_code_range_spans_its_k_range_and_the_code_range_stays_k_a():
    """env.code_k_range = "free" (the precision lift's untried fix): k_range [0, 60] per cm
    maps a = -1, 0, 1 to K = 0, 30, 60 per cm for vic and pd, while the code's symmetric range
    keeps K = k a (its floor exactly -1). Catches the floor not reaching ThesisCodeParams,
    `thesis_code_impedance` ignoring it (for vic or pd), and the code's own map moved by it."""
    a = jnp.array([-1.0, 0.0, 1.0])
    free = vcfg.load(SMOKE, [*CODE, 'env.code_k_range="free"', "env.k_range=[0.0, 60.0]"])
    code = free.hyper().env.code
    assert (code.k_floor, code.k_high, code.k_pd_high) == (0.0, 60.0, 60.0)
    for ctrl in ("vic", "pd"):
        k = dyn.thesis_code_impedance(ctrl, a, code).k[:3]
        np.testing.assert_allclose(k, [0.0, 30.0, 60.0])
    own = vcfg.load(SMOKE, CODE).hyper().env.code
    assert own.k_floor == -1.0
    for ctrl in ("vic", "pd"):
        np.testing.assert_array_equal(dyn.thesis_code_impedance(ctrl, a, own).k[:3], 12.0 * a)


def test_config_builds_the_code_params_and_the_interface():
    """Catches a config field not reaching ThesisCodeParams (or reaching the wrong one), the
    K_a sign not following the phase, and create() not choosing the code's interface."""
    cfg = vcfg.load(THESIS_CODE / "lift_vic_1_4kg.toml")
    code, spec = cfg.hyper().env.code, cfg.spec().env
    want = dyn.thesis_code_params("lift")
    assert code == want._replace(k_pd_high=12.0)  # the listings' lift constants
    assert (spec.law, spec.control_dt, spec.settle_dt) == ("thesis_code", 0.2, 0.3)
    assert spec.period == pytest.approx(0.5)
    restoring = vcfg.with_values(cfg, {"env.k_ad_sign": "restoring"}).hyper().env.code
    assert restoring.k_a_sign == 1.0 and code.k_a_sign == -1.0
    approach = vcfg.load(THESIS_CODE / "approach_vic_1_4kg.toml")
    assert approach.hyper().env.code == dyn.thesis_code_params("approach")
    pd = vcfg.load(THESIS_CODE / "lift_pd_1_2p5kg.toml")
    assert pd.hyper().env.code.k_pd_high == 60.0 and pd.hyper().env.mass_high == 2.5
    assert isinstance(E.UR5Env.create(spec).interface, E.ThesisCodeAdmittance)


def test_thesis_code_configs_carry_the_code_noise_in_raw_action_units():
    """The code added sigma 0.1 to the raw action (K per cm) and clipped the target noise at
    0.2 (its listing 1, get_action / evaluate): in vicjax's normalised actions that is 0.1 / k
    with k the range's bound. Catches the thesis text's 0.1 (12x more in the lift) copied in."""
    for name, k in (("lift_vic_1_4kg", 12), ("approach_vic_1_4kg", 6), ("lift_pd_1_2p5kg", 60)):
        t = vcfg.load(THESIS_CODE / f"{name}.toml").td3
        assert t.explore_noise == pytest.approx(0.1 / k)
        assert t.target_noise == pytest.approx(0.1 / k)
        assert t.target_noise_clip == pytest.approx(0.2 / k)


def test_the_measured_point_is_observed_rewarded_and_judged_while_the_law_drives_the_tcp():
    """env.measure_offset (the thesis lift code's finger-link point, 5.6 cm above the point
    its law drives; benchmarks/finger_link.py): from the same start, a step with and without
    it moves the arm identically, while the observation's point, the per-axis distance and
    the reward's distance are the TCP's plus the offset. Both in the one compiled step (the
    offset is traced). Catches the offset fed to the law (the physics would differ), left out
    of the observation, the metrics or the reward, or applied with its sign flipped."""
    _, transition = _env("plain")
    reset, _, _ = _programs()
    off = np.array([0.0, 0.0, 0.056])
    p0, p1 = _params(), _params()._replace(measure_offset=tuple(off))
    a = _actions((1.0, 1.0, 1.0))
    s0, s1 = reset(jax.random.PRNGKey(0), p0), reset(jax.random.PRNGKey(0), p1)
    np.testing.assert_array_equal(np.asarray(s0.data.qpos), np.asarray(s1.data.qpos))
    seen0, seen1 = (np.asarray(E.UR5Env.obs_position(s.obs)) for s in (s0, s1))
    np.testing.assert_allclose(seen1 - seen0, np.tile(off, (N, 1)), atol=1e-5)
    n0, n1 = transition(s0, a, p0), transition(s1, a, p1)
    np.testing.assert_array_equal(np.asarray(n0.data.qpos), np.asarray(n1.data.qpos))
    tcp = np.asarray(E.UR5Env.obs_position(n0.obs))  # offset 0: the TCP itself
    np.testing.assert_allclose(np.asarray(E.UR5Env.obs_position(n1.obs)), tcp + off, atol=1e-5)
    goal = np.asarray(n1.goal)
    np.testing.assert_allclose(np.asarray(n1.metrics.dist), np.abs(goal - tcp - off), atol=1e-5)
    d0, d1 = (np.linalg.norm(goal - tcp - o, axis=1) for o in (0.0, off))
    assert not np.asarray(n1.metrics.success).any()  # no arrival bonus in the first step
    np.testing.assert_allclose(np.asarray(n1.reward - n0.reward), -100.0 * (d1 - d0), atol=1e-3)
