"""A short demonstration of the scene and the law: a cube grasped, the arm holding a goal.

`python -m vicjax.demo [--mass 4] [--seconds 2] [--envs 4]` grasps a cube, runs the impedance
law in both interfaces for a few simulated seconds across a small batch of masses, and prints
how far the goal and the cube ended from the TCP. The test suite uses `hold_cube` too.
"""

from __future__ import annotations

import argparse
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from vicjax import dynamics as dyn
from vicjax import kinematics, robot

BOX_LOW = (0.30, -0.22, 0.02)
BOX_HIGH = (0.70, 0.22, 0.47)


class HoldTrace(NamedTuple):
    tcp: jax.Array  # (steps, 3) TCP position after each control step
    cube: jax.Array  # (steps, 3) cube centre
    qpos: jax.Array  # (steps, nq)
    finite: jax.Array  # (steps,) whether the whole state stayed finite


def hold_cube(
    r: robot.Robot,
    mass,
    goal=(0.45, 0.0, 0.2),
    seconds: float = 2.0,
    control_dt: float = 0.05,
    controller: str = "vic",
    action=(1.0, 1.0, 1.0),
    law: dyn.LawParams | None = None,
    ik_iters: int = 8,
) -> HoldTrace:
    """Starts with the cube grasped at `goal` and runs the law there for `seconds`.

    Admittance interface: W -> admittance -> position command -> IK -> joint servos, once per
    control period. Torque interface: tau = J^T W at every physics step. Returns one trace
    entry per control period. Pure in its array inputs; vmap it over `mass`.
    """
    law = law or dyn.LawParams(k_low=0.0, xi=0.05)
    n_sub = int(round(control_dt / r.timestep))
    steps = int(round(seconds / control_dt))
    q_home = jnp.asarray(kinematics.Q_HOME)
    _, r_grasp = kinematics.tcp_pose(q_home)
    goal = jnp.asarray(goal, q_home.dtype)
    q_goal = dyn.ik_dls(kinematics.tcp_kinematics, q_home, goal, r_grasp, 30)
    act = jnp.asarray(action, q_home.dtype)
    box_lo, box_hi = jnp.asarray(BOX_LOW), jnp.asarray(BOX_HIGH)
    torque_limit = jnp.asarray(r.torque_limit, q_home.dtype)
    m = robot.with_cube_mass(r, r.model, mass)
    d = mjx.make_data(m).replace(qpos=robot.grasp_qpos(r, q_goal))
    ctrl = jnp.zeros(m.nu, q_home.dtype).at[r.finger_act].set(0.0)
    if r.interface == "admittance":
        ctrl = ctrl.at[r.arm_act].set(q_goal)
    d = d.replace(ctrl=ctrl)

    def law_inputs(d):
        s = robot.arm_state(r, m, d)
        err = jnp.concatenate([goal - s.pos, kinematics.orientation_error(s.rot, r_grasp)])
        xdot = s.jac @ s.qdot
        ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
        return s, err, xdot, ts

    def torque_ctrl(d):
        s, err, xdot, ts = law_inputs(d)
        tau = dyn.torque_command(controller, act, err, xdot, ts, s.jac, torque_limit, law)
        return d.ctrl.at[r.arm_act].set(tau)

    def control_step(d, _):
        if r.interface == "admittance":
            d = mjx.forward(m, d)
            s, err, xdot, ts = law_inputs(d)
            p_c = dyn.admittance_position(
                controller, "lift", act, err, xdot, ts, s.pos, mass, control_dt, box_lo, box_hi, law
            )
            q_c = dyn.ik_dls(kinematics.tcp_kinematics, s.q, p_c, r_grasp, ik_iters)
            d = d.replace(ctrl=d.ctrl.at[r.arm_act].set(q_c))
            d = jax.lax.fori_loop(0, n_sub, lambda _, dd: mjx.step(m, dd), d)
        else:
            d = jax.lax.fori_loop(
                0, n_sub, lambda _, dd: robot.controlled_step(m, dd, torque_ctrl), d
            )
        d = mjx.kinematics(m, d)
        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        return d, HoldTrace(d.site_xpos[r.tcp_site], d.xpos[r.cube_body], d.qpos, finite)

    _, trace = jax.lax.scan(control_step, d, None, length=steps)
    return trace


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mass", type=float, default=4.0, help="heaviest cube mass in kg")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--envs", type=int, default=4)
    args = ap.parse_args(argv)
    masses = np.linspace(1.0, args.mass, args.envs)
    robot.check_cube_mass(masses, args.envs)
    print(f"{'interface':<11} {'mass kg':>7} {'goal-TCP mm':>12} {'cube-TCP mm':>12}  finite")
    for interface in robot.INTERFACES:
        r = robot.load(interface)
        t0 = time.perf_counter()
        run = jax.jit(jax.vmap(lambda mm, r=r: hold_cube(r, mm, seconds=args.seconds)))
        trace = jax.block_until_ready(run(jnp.asarray(masses, jnp.float32)))
        wall = time.perf_counter() - t0
        goal = np.array([0.45, 0.0, 0.2])
        for i, mm in enumerate(masses):
            tcp, cube = np.asarray(trace.tcp[i, -1]), np.asarray(trace.cube[i, -1])
            print(
                f"{interface:<11} {mm:7.2f} {1e3 * np.linalg.norm(goal - tcp):12.1f}"
                f" {1e3 * np.linalg.norm(cube - tcp):12.2f}  {bool(trace.finite[i].all())}"
            )
        print(f"  ({args.envs} envs x {args.seconds} s simulated in {wall:.1f} s incl. compile)")


if __name__ == "__main__":
    main()
