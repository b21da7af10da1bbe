"""The committed MJCF files are what assets/generate.py writes, and they load with the names,
actuators and options the rest of vicjax relies on."""

import importlib.util
from pathlib import Path

import mujoco
import numpy as np

ASSETS = Path(__file__).resolve().parents[1] / "assets"


def _generator():
    spec = importlib.util.spec_from_file_location("generate", ASSETS / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_xml_matches_generator():
    gen = _generator()
    assert (ASSETS / "ur5.xml").read_text() == gen.render_ur5()
    assert (ASSETS / "lift_scene.xml").read_text() == gen.render_scene()


def test_ur5_names_limits_and_both_interfaces():
    m = mujoco.MjModel.from_xml_path(str(ASSETS / "ur5.xml"))
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names == ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    np.testing.assert_allclose(m.jnt_actfrcrange[:, 1], [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(m.jnt_range[:, 1], [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3)
    kinds = {m.actuator(i).name.split("_")[0] for i in range(m.nu)}
    assert kinds == {"servo", "motor"}
    np.testing.assert_allclose(m.body_mass[2:], [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    # every inertia tensor is physical: positive, and satisfies the triangle inequality
    for i in range(2, m.nbody):
        a, b, c = m.body_inertia[i]
        assert min(a, b, c) > 0 and a + b >= c and a + c >= b and b + c >= a


def test_scene_collides_only_fingers_cube_table():
    m = mujoco.MjModel.from_xml_path(str(ASSETS / "lift_scene.xml"))
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    pairs = {
        frozenset((m.geom(int(m.pair_geom1[i])).name, m.geom(int(m.pair_geom2[i])).name))
        for i in range(m.npair)
    }
    assert pairs == {
        frozenset(("pad_left", "cube")),
        frozenset(("pad_right", "cube")),
        frozenset(("cube", "table")),
    }
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio >= 10
    gripper = sum(m.body_mass[m.body(n).id] for n in ("gripper", "finger_left", "finger_right"))
    assert abs(gripper - 0.9) < 0.05
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    left, right = d.geom_xpos[m.geom("pad_left").id], d.geom_xpos[m.geom("pad_right").id]
    opening = np.linalg.norm(left - right) - 2 * m.geom_size[m.geom("pad_left").id, 1]
    np.testing.assert_allclose(opening, 0.085, atol=1e-9)
    tcp = d.site_xpos[m.site("tcp").id]
    flange = d.site_xpos[m.site("flange").id]
    np.testing.assert_allclose(np.linalg.norm(tcp - flange), 0.15, atol=1e-9)
    np.testing.assert_allclose(tcp, 0.5 * (left + right), atol=1e-9)
