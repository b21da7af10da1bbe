"""A 4 kg cube stays in the gripper while the law holds a goal 0.2 m above the table for 2 s
of simulated time, in both interfaces."""

import jax
import numpy as np
import pytest

from vicjax import robot
from vicjax.demo import hold_cube


@pytest.mark.parametrize("interface", robot.INTERFACES)
def test_4kg_cube_held_for_two_seconds(interface):
    r = robot.load(interface)
    trace = jax.jit(lambda m: hold_cube(r, m, goal=(0.45, 0.0, 0.2), seconds=2.0))(4.0)
    assert bool(np.all(trace.finite))
    assert trace.tcp.shape[0] == 40  # 2 s of 0.05 s control periods
    slip = np.linalg.norm(np.asarray(trace.cube) - np.asarray(trace.tcp), axis=1)
    assert slip.max() < 5e-3, slip
    # the arm really holds the goal, sagging under the 4 kg load by no more than a few cm
    tcp = np.asarray(trace.tcp)
    assert np.abs(tcp[:, 2] - 0.2).max() < 0.05
    assert np.linalg.norm(tcp[-1, :2] - [0.45, 0.0]) < 0.01
