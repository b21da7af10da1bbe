"""Loading the scene: names resolved, the interfaces' actuators, mass validation (host side,
no JAX program). The arm's quantities are tests/test_arm_model.py's; the engines' per-world
masses tests/test_engines.py's."""

import numpy as np
import pytest

from vicjax import robot


def test_interfaces_set_up_their_actuators():
    """Catches the torque interface leaving the position servos on (they would fight the
    motors) and the admittance interface driving the motors."""
    adm, tq = robot.load("admittance"), robot.load("torque")
    servos = adm.arm_act
    assert np.all(adm.mj_model.actuator_gainprm[servos, 0] > 0)
    assert np.all(tq.mj_model.actuator_gainprm[servos, 0] == 0)
    assert np.all(tq.mj_model.actuator_biasprm[servos, :3] == 0)
    assert not set(tq.arm_act) & set(servos)
    np.testing.assert_allclose(tq.torque_limit, [150, 150, 150, 28, 28, 28])
    assert tq.ref_cube_mass == 1.0 and tq.cube_half == pytest.approx(0.025)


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
    with pytest.raises(ValueError, match=match):
        robot.check_cube_mass(mass, num_envs=n)


def test_bad_interface_servo_and_scene_refused(tmp_path):
    with pytest.raises(ValueError, match="interface must be one of"):
        robot.load("velocity")
    with pytest.raises(ValueError, match="needs the admittance interface"):
        robot.load("torque", servo="gravcomp")
    with pytest.raises(FileNotFoundError, match="scene file not found"):
        robot.load("torque", scene=tmp_path / "missing.xml")
