"""The place task (issue 34, `vicjax.env.place`): its addition to the scene (the touch sensor
under the cube), its stages, its reward's contact term, and one episode on the C engine that
shows the trade the task is built on (a stiffness that hovers a heavy cube breaks the force
limit at the set-down)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vicjax import config as vcfg
from vicjax import dynamics as dyn
from vicjax import env as E
from vicjax import robot
from vicjax.env import place

CONFIG = "experiments/place/torque_vic.toml"


def _alone(m: mujoco.MjModel, mass: float, steps: int = 300) -> mujoco.MjData:
    """The scene with the cube at `mass` resting on the table, the arm far from it."""
    cube = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "cube")
    m.body_mass[cube] = mass
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    adr = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "cube")]
    d.qpos[adr : adr + 3] = (0.45, 0.0, 0.025)
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return d


def test_the_touch_sensor_reads_the_tables_push_and_only_the_place_scene_has_it():
    """A cube resting alone reads its weight; no other task's scene changes. Catches a slab
    that misses a box's corner contacts (reads 0), one placed on the top face, and the
    place task's sensor leaking into every scene (MJX would compute it at every step)."""
    plain = robot.load("torque")
    assert plain.mj_model.nsensordata == 0
    for phase, name in (("approach", "thesis"), ("lift", "thesis"), ("lift", "precision")):
        assert E.task_class(phase, name).additions is None
    r = robot.load("torque", additions=place.PlaceTask.additions)
    assert r.mj_model.nsensordata == 1
    for mass in (1.0, 3.5):
        d = _alone(r.mj_model, mass)
        push = d.sensordata[robot.sensor_adr(r, place.TOUCH)]
        assert push == pytest.approx(mass * dyn.GRAVITY, rel=0.02)


def test_the_stages_aim_and_open_as_declared():
    """Hover CARRY above the target, ramp down to place_depth below the rest, press, rest,
    retreat; the fingers squeeze until the release and open from it. Catches the press's
    sign flipped (the cube would be put down 1 cm above the table), a ramp that jumps, the
    stages out of order, and the fingers opened before the cube is down."""
    r = robot.load("torque", additions=place.PlaceTask.additions)
    task = place.PlaceTask(goal_mode="random", steps=50)
    assert task.bounds() == (15, 30, 35, 40)
    p = E.EnvParams(task=place.PlaceParams(place_depth=0.012))
    goal = jnp.array([0.5, 0.1, r.cube_half])
    dz = [float(task.setpoint(goal, t, p)[2] - goal[2]) for t in range(50)]
    ramp = [place.CARRY + (i + 1) / 15 * (-0.012 - place.CARRY) for i in range(15)]
    want = [place.CARRY] * 15 + ramp + [-0.012] * 5 + [0.0] * 5 + [place.RETREAT] * 10
    np.testing.assert_allclose(dz, want, atol=1e-6)
    assert np.all(np.diff(dz[14:30]) < 0)  # down all the way, in steps of a fifteenth
    for t in (0, 20, 32):
        np.testing.assert_allclose(task.setpoint(goal, t, p)[:2], goal[:2])

    class Rig:
        robot = r

    phys = E.Physics(jnp.zeros(r.mj_model.nq), jnp.zeros(r.mj_model.nv), jnp.zeros(r.mj_model.nu))
    opening = [float(task.fingers(Rig, phys, t).ctrl[r.finger_act][0]) for t in range(50)]
    assert opening == [0.0] * 35 + [pytest.approx(r.finger_open)] * 15


def test_the_contact_term_costs_only_beyond_the_limit():
    """The reward's fourth term: nothing up to force_limit, -force_cost per N beyond it.
    Catches the term's sign flipped (a push earning reward) and the limit ignored."""
    p = E.EnvParams(
        hold_bonus=10.0, stiffness_cost=1.0,
        task=place.PlaceParams(force_limit=20.0, force_cost=0.5),
    )  # fmt: skip
    diff, k = jnp.array([0.0, 0.0, 0.004]), jnp.array([1000.0, 1000.0, 1000.0])
    base = E.precision_reward(diff, True, k, p)
    r = place.PlaceTask.reward
    assert float(r(diff, False, True, k, 19.0, p)) == pytest.approx(float(base))
    assert float(r(diff, False, True, k, 30.0, p)) == pytest.approx(float(base) - 5.0)


@pytest.fixture(scope="module")
def episode():
    """One episode of four worlds on the C engine, constant actions: a 4 kg cube stiff
    (K 8 kN/m) and soft (1.2 kN/m), a 1 kg cube stiff and at 1.5 kN/m (whose push, 20-50 N
    with the start, lies about the limit: the arm's own momentum, not the cube's weight)."""
    cfg = vcfg.load(CONFIG, ["env.num_envs=4"])
    env = E.UR5Env.create(cfg.spec().env)
    p = cfg.hyper().env
    state = env.reset(jax.random.PRNGKey(3), p)
    state = state._replace(mass=jnp.array([4.0, 4.0, 1.0, 1.0], state.mass.dtype))
    a_soft, a_mid = (2.0 * k / 8000.0 - 1.0 for k in (1200.0, 1500.0))
    act = jnp.array([[1.0] * 3, [a_soft] * 3, [1.0] * 3, [a_mid] * 3])
    step = jax.jit(lambda s: env.transition(s, act, p))
    trace = []
    for _ in range(cfg.env.episode_steps):
        state = step(state)
        trace.append(jax.device_get(state))
    return env, p, trace


def test_a_stiffness_that_hovers_a_heavy_cube_breaks_the_force_limit(episode):
    """The trade the task is built on, measured: at 8 kN/m the 4 kg cube hovers within 1 cm
    and the set-down pushes beyond weight + force_limit; at 1.2 kN/m it sags out of the hover
    radius and is put down inside the limit. Catches the force measured with the wrong sign
    or without the weight taken off, the press not reaching the table, and the pads counted
    as the table's push (the hover would already read the 60 N squeeze)."""
    env, p, trace = episode
    hover_end = env.task.bounds()[0] - 1
    dist = np.linalg.norm(trace[hover_end].metrics.dist, axis=-1)
    assert dist[0] <= 0.01 < dist[1]
    assert np.all(trace[hover_end].peak_force == 0.0)  # nothing touches the table in the air
    peak = trace[-1].peak_force
    assert peak[0] > p.task.force_limit > peak[1]


def test_the_cube_is_left_on_the_table_and_held_means_placed(episode):
    """After the release the fingers are open and every cube rests on the table with the
    TCP above it; held at the end needs the cube in place and the force limit kept. Catches
    a release that carries the cube away on the retreat, held granted to a world that broke
    the force limit, and a task that no constant can place (held never true)."""
    env, p, trace = episode
    r = env.robot
    last = trace[-1]
    cube = last.data.qpos[:, r.cube_qpos[:3]]
    np.testing.assert_allclose(cube[:, 2], r.cube_half, atol=place.REST_TOL)
    assert np.all(last.data.ctrl[:, r.finger_act] > 0.9 * r.finger_open)
    broke = last.peak_force > p.task.force_limit
    assert broke[0] and broke[2] and not last.metrics.held[0] and not last.metrics.held[2]
    assert last.metrics.held[1]  # the soft 4 kg world: put down inside the limit, left there


def test_both_engines_report_the_peak_of_a_period_alike():
    """MJX and C MuJoCo return the same per-period peak of the touch sensor: a 2 kg cube
    dropped from 2 mm onto the table, one period of 25 physics steps with the arm's servos
    holding it far away. Catches an engine that returns the last step's reading instead of
    the period's largest (the impact is over within the period: the last reads the weight),
    and the sensor left out of one engine's output."""
    from vicjax.env.engine_mjx import MjxEngine
    from vicjax.env.engine_mujoco import MujocoEngine

    r = robot.load("admittance", additions=place.PlaceTask.additions)
    m = r.mj_model
    qpos = np.array(m.qpos0, np.float32)
    qpos[r.cube_qpos[:3]] = (0.45, 0.0, r.cube_half + 0.002)
    ctrl = np.zeros(m.nu, np.float32)
    ctrl[r.arm_act] = qpos[r.arm_qpos]  # the servos hold the arm where it is
    phys = E.Physics(jnp.asarray(qpos), jnp.zeros(m.nv, jnp.float32), jnp.asarray(ctrl))
    seq = jnp.tile(jnp.asarray(ctrl), (25, 1))
    mass = jnp.float32(2.0)
    out = {}
    for cls in (MujocoEngine, MjxEngine):
        eng = cls.create(r)
        out[cls.name] = jax.jit(eng.run)(mass, phys, seq)
    adr = robot.sensor_adr(r, place.TOUCH)
    c, x = (float(out[k].sensed[adr]) for k in ("mujoco", "mjx"))
    weight = 2.0 * dyn.GRAVITY
    assert c > 1.5 * weight and x > 1.5 * weight  # the landing, not the rest
    assert x == pytest.approx(c, rel=0.05)


def test_an_environment_made_without_a_config_has_its_tasks_settings():
    """`UR5Env.default_params` (what the Brax and gymnax adapters use when given no params):
    the task's own settings at their declared defaults, () for a task without any. Catches
    an adapter that builds the place task with EnvParams() (no settings: the step fails on
    params.task.force_limit) and defaults that drift from the task's declaration."""
    cfg = vcfg.load(CONFIG, ["env.num_envs=1"])
    env = E.UR5Env.create(cfg.spec().env)
    assert env.default_params().task == place.PlaceParams() == cfg.hyper().env.task
    thesis = E.UR5Env.create(E.EnvConfig(phase="lift", interface="torque", engine="mujoco"))
    assert thesis.default_params() == E.EnvParams()
