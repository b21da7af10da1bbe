"""Raw `mjx.step` physics throughput of the lift scene against vicjax's environment, both in
physics steps per second, for several batch sizes, in one run on one device.

    python benchmarks/env_throughput.py [--envs 1024 4096 16384] [--interface admittance torque]
                                         [--out results/bench/env_throughput.json]

Raw: the same scene (with the interface's actuators and each environment's cube mass), a batch
of grasped-cube states, fixed controls, `jax.vmap(mjx.step)` scanned for as many physics steps
as the env does per call. (The C MuJoCo engine's counterpart is benchmarks/engine_cpu.py.)
Env: `UR5Env.step` (law, IK or per-substep torque law, substeps, reward, auto-reset) with
random actions, for a chunk of control steps. Its `EnvParams` are an argument of the program,
traced as in training (the controller is a traced index into `vicjax.dynamics.CONTROLLERS`).
Every program is compiled ahead of time, so compile time is reported apart from run time
(compile times are of programs compiled side by side in threads, so each is an upper bound).
Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax
from _report import best_time, write_json

from vicjax import dynamics as dyn
from vicjax import env as vic_env
from vicjax._mjx import mjx

CONTROL_STEPS = 10  # control steps per timed call


class Case:
    """One (interface, batch) pair: its env, reset state and the two programs to time."""

    def __init__(self, interface: str, n: int, control_dt: float):
        self.interface, self.n = interface, n
        cfg = vic_env.EnvConfig(
            phase="lift", interface=interface, obs="rich", num_envs=n, control_dt=control_dt
        )
        self.cfg = cfg
        env = vic_env.UR5Env.create(cfg)
        law = dyn.LawParams(k_low=0.0, k_high=1500.0, xi=0.2)
        self.params = vic_env.EnvParams(law=law, controller=dyn.CONTROLLERS.index("vic"))
        steps = CONTROL_STEPS * cfg.substeps

        def reset(key, params):
            return env.reset(key, params)

        def raw(s):
            m, d, axes = env.engine.batch(s.mass, s.data)

            def body(dd, _):
                return jax.vmap(mjx.step, in_axes=(axes, 0))(m, dd), None

            return jax.lax.scan(body, d, None, length=steps)[0]

        def run_env(s, key, params):
            def body(carry, k):
                a = jax.random.uniform(k, (n, 3), minval=-1.0, maxval=1.0)
                return env.step(carry, a, params), None

            return jax.lax.scan(body, s, jax.random.split(key, CONTROL_STEPS))[0]

        self.fns = {"reset": reset, "raw": raw, "env": run_env}
        key, p = jax.random.PRNGKey(0), self.params
        shape = jax.eval_shape(reset, key, p)
        self.args = {"reset": (key, p), "raw": (shape,), "env": (shape, key, p)}
        self.compiled: dict = {}
        self.compile_s: dict = {}

    def compile(self, name: str) -> None:
        t0 = time.perf_counter()
        self.compiled[name] = jax.jit(self.fns[name]).lower(*self.args[name]).compile()
        self.compile_s[name] = time.perf_counter() - t0

    def measure(self) -> dict:
        p = self.params
        state = jax.block_until_ready(self.compiled["reset"](jax.random.PRNGKey(0), p))
        t_raw = best_time(self.compiled["raw"], state)
        t_env = best_time(self.compiled["env"], state, jax.random.PRNGKey(1), p)
        physics_steps = CONTROL_STEPS * self.cfg.substeps * self.n
        return {
            "interface": self.interface,
            "num_envs": self.n,
            "substeps": self.cfg.substeps,
            "physics_dt": self.cfg.physics_dt,
            "raw_steps_per_s": physics_steps / t_raw,
            "env_steps_per_s": physics_steps / t_env,
            "ratio": t_raw / t_env,
            "raw_compile_s": self.compile_s["raw"],
            "env_compile_s": self.compile_s["env"],
        }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--interface", nargs="+", default=["admittance", "torque"])
    ap.add_argument("--control-dt", type=float, default=0.1)
    ap.add_argument("--out", default="results/bench/env_throughput.json")
    ap.add_argument(
        "--compile-threads",
        type=int,
        default=8,
        help="XLA compiles the programs in parallel threads first (compile time is CPU time, "
        "and a fresh GPU machine has many cores); timing then runs one program at a time",
    )
    args = ap.parse_args(argv)
    cases = [Case(i, n, args.control_dt) for i in args.interface for n in args.envs]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.compile_threads) as pool:
        jobs = [pool.submit(c.compile, name) for c in cases for name in ("env", "raw", "reset")]
        for j in jobs:
            j.result()
    print(f"compiled {3 * len(cases)} programs in {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    print(
        f"{'interface':<11} {'envs':>6} {'raw steps/s':>13} {'env steps/s':>13} {'env/raw':>8}"
        f" {'compile raw/env s':>18}",
        flush=True,
    )
    for case in cases:
        r = case.measure()
        rows.append(r)
        print(
            f"{case.interface:<11} {case.n:>6} {r['raw_steps_per_s']:>13,.0f} "
            f"{r['env_steps_per_s']:>13,.0f} {r['ratio']:>8.2f} "
            f"{r['raw_compile_s']:>8.1f}/{r['env_compile_s']:<8.1f}",
            flush=True,
        )
    write_json(args.out, control_steps_per_call=CONTROL_STEPS, rows=rows)


if __name__ == "__main__":
    main()
