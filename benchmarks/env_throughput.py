"""Raw `mjx.step` physics throughput of the lift scene against vicjax's environment, both in
physics steps per second, for several batch sizes, in one run on one device.

    python benchmarks/env_throughput.py [--envs 1024 4096 16384] [--interface admittance torque]
                                         [--out results/bench/env_throughput.json]

Raw: the same scene (with the interface's actuators), a batch of grasped-cube states, fixed
controls, `jax.vmap(mjx.step)` scanned for as many physics steps as the env does per call.
Env: `LiftEnv.step` (law, IK or per-substep torque law, substeps, reward, auto-reset) with
random actions, for a chunk of control steps. Compile time is reported apart from run time.
Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from datetime import date
from pathlib import Path

import jax

from vicjax import dynamics as dyn
from vicjax import env as vic_env
from vicjax._mjx import mjx

CONTROL_STEPS = 10  # control steps per timed call


def _time(fn, *args, repeats=3):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best, out


def bench(interface: str, n: int, control_dt: float) -> dict:
    cfg = vic_env.EnvConfig(
        phase="lift", interface=interface, obs="rich", num_envs=n, control_dt=control_dt
    )
    env = vic_env.LiftEnv.create(cfg)
    law = dyn.LawParams(k_low=0.0, k_high=1200.0, xi=0.1)
    params = vic_env.default_params(cfg, law=law)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
    physics_steps = CONTROL_STEPS * cfg.substeps * n

    m = env.robot.model

    @jax.jit
    def raw(d):
        def body(dd, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(m, dd), None

        return jax.lax.scan(body, d, None, length=CONTROL_STEPS * cfg.substeps)[0]

    c_raw, t_raw, _ = _time(raw, state.data)

    @jax.jit
    def run_env(s, key):
        def body(carry, k):
            a = jax.random.uniform(k, (n, 3), minval=-1.0, maxval=1.0)
            return env.step(carry, a, params), None

        return jax.lax.scan(body, s, jax.random.split(key, CONTROL_STEPS))[0]

    c_env, t_env, _ = _time(run_env, state, jax.random.PRNGKey(1))
    return {
        "interface": interface,
        "num_envs": n,
        "substeps": cfg.substeps,
        "physics_dt": cfg.physics_dt,
        "raw_steps_per_s": physics_steps / t_raw,
        "env_steps_per_s": physics_steps / t_env,
        "ratio": t_raw / t_env,
        "raw_compile_s": c_raw,
        "env_compile_s": c_env,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--interface", nargs="+", default=["admittance", "torque"])
    ap.add_argument("--control-dt", type=float, default=0.1)
    ap.add_argument("--out", default="results/bench/env_throughput.json")
    args = ap.parse_args(argv)
    rows = []
    print(
        f"{'interface':<11} {'envs':>6} {'raw steps/s':>13} {'env steps/s':>13} {'env/raw':>8}"
        f" {'compile raw/env s':>18}",
        flush=True,
    )
    for interface in args.interface:
        for n in args.envs:
            r = bench(interface, n, args.control_dt)
            rows.append(r)
            print(
                f"{interface:<11} {n:>6} {r['raw_steps_per_s']:>13,.0f} "
                f"{r['env_steps_per_s']:>13,.0f} {r['ratio']:>8.2f} "
                f"{r['raw_compile_s']:>8.1f}/{r['env_compile_s']:<8.1f}",
                flush=True,
            )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "date": date.today().isoformat(),
        "device": jax.devices()[0].device_kind,
        "jax": jax.__version__,
        "python": platform.python_version(),
        "control_steps_per_call": CONTROL_STEPS,
        "rows": rows,
    }
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
