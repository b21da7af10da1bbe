"""A short demonstration of the scene and the law: cubes grasped, the arm holding a goal.

`python -m vicjax.demo [--mass 4] [--seconds 2] [--envs 4] [--engine mujoco|mjx]` grasps a cube
of a different mass in each environment at a goal 0.2 m above the table, runs the impedance law
there in both interfaces for a few simulated seconds, and prints how far the TCP sagged and the
cube slipped. The default engine is C MuJoCo (seconds on any CPU); `--engine mjx` runs MJX.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import dynamics as dyn
from vicjax import env as vic_env
from vicjax import robot

GOAL = (0.45, 0.0, 0.2)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mass", type=float, default=4.0, help="heaviest cube mass in kg")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--engine", choices=vic_env.ENGINES, default="mujoco")
    args = ap.parse_args(argv)
    masses = np.linspace(1.0, args.mass, args.envs)
    robot.check_cube_mass(masses, args.envs)
    print(f"{'interface':<11} {'mass kg':>7} {'sag mm':>8} {'slip mm':>8}")
    for interface, dt in (("admittance", 0.05), ("torque", 0.1)):
        cfg = vic_env.EnvConfig(
            phase="lift",
            interface=interface,
            num_envs=args.envs,
            control_dt=dt,
            episode_steps=10_000,
            engine=args.engine,
        )
        env = vic_env.UR5Env.create(cfg)
        p = vic_env.EnvParams(
            law=dyn.LawParams(k_low=0.0, k_high=1200.0, xi=0.05), success_dist=0.0
        )
        t0 = time.perf_counter()
        s = jax.jit(env.reset)(jax.random.PRNGKey(0), p)
        goal = jnp.broadcast_to(jnp.asarray(GOAL), (args.envs, 3))
        s = s._replace(goal=goal, mass=jnp.asarray(masses, s.mass.dtype))
        s = jax.jit(env.grasp_at)(s, goal)
        step = jax.jit(env.step)
        for _ in range(int(round(args.seconds / dt))):
            s = step(s, jnp.ones((args.envs, 3)), p)
        r = env.robot
        tcp = np.asarray(
            jax.vmap(lambda q: vic_env.kinematics.tcp_pose(q)[0])(s.data.qpos[:, r.arm_qpos])
        )
        cube = np.asarray(s.data.qpos[:, r.cube_qpos[:3]])
        for i, m in enumerate(masses):
            print(
                f"{interface:<11} {m:7.2f} {1e3 * (GOAL[2] - tcp[i, 2]):8.1f}"
                f" {1e3 * np.linalg.norm(cube[i] - tcp[i]):8.2f}"
            )
        print(
            f"  ({args.envs} envs x {args.seconds} s simulated on {args.engine} in "
            f"{time.perf_counter() - t0:.1f} s, compilation included)"
        )


if __name__ == "__main__":
    main()
