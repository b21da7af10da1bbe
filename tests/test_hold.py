"""A 4 kg cube stays in the gripper while the law holds a goal 0.2 m above the table for 2 s
of simulated time, in both interfaces (through the environments' own step)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_env import N, _env

from vicjax import dynamics as dyn
from vicjax import env as E

GOAL = (0.45, 0.0, 0.2)

# one worker compiles this module's programs once (pytest-xdist --dist loadgroup)
pytestmark = pytest.mark.xdist_group("env")


@pytest.mark.parametrize("interface, control_dt", [("admittance", 0.04), ("torque", 0.1)])
def test_4kg_cube_held_for_two_seconds(interface, control_dt):
    env, reset, step = _env(interface=interface, control_dt=control_dt)
    # success never ends the episode here (radius 0); "dropped" fires at 5 mm of slip
    p = E.EnvParams(
        law=dyn.LawParams(k_low=0.0, k_high=1200.0, xi=0.05),
        mass_low=4.0,
        mass_high=4.0,
        success_dist=0.0,
        drop_dist=0.005,
    )
    s = reset(jax.random.PRNGKey(7), p)
    goal = jnp.broadcast_to(jnp.asarray(GOAL), (N, 3))
    s = jax.jit(env.grasp_at)(s._replace(goal=goal), goal)
    r = env.robot
    steps = int(round(2.0 / control_dt))
    worst = np.zeros(N)
    for i in range(steps):
        s = step(s, jnp.ones((N, 3)), p)
        assert not np.any(s.metrics.dropped), f"slipped > 5 mm at step {i + 1}"
        assert not np.any(s.metrics.diverged | s.metrics.success)
        assert np.all(np.isfinite(s.obs)) and np.all(np.isfinite(s.data.qpos))
        if i + 1 < steps or not np.any(s.metrics.done):  # the last step resets
            tcp = jax.vmap(lambda q: E.kinematics.tcp_pose(q)[0])(s.data.qpos[:, r.arm_qpos])
            cube = s.data.qpos[:, r.cube_qpos[:3]]
            worst = np.maximum(worst, np.linalg.norm(np.asarray(cube - tcp), axis=1))
            # the arm really holds the goal, sagging under the load by a few cm at most
            assert np.all(np.abs(np.asarray(tcp[:, 2]) - GOAL[2]) < 0.05)
    np.testing.assert_array_equal(np.asarray(s.mass), 4.0)
    assert worst.max() < 5e-3
