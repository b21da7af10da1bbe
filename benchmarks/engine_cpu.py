"""The C MuJoCo engine on a CPU: the environment against raw `mujoco.rollout` and against MJX on
the same CPU, and training throughput with TD3's updates included.

    python benchmarks/engine_cpu.py [--envs 256 1024 4096] [--mjx-envs 128] [--control-steps 4]
        [--train lift_vic precision_torque] [--out results/bench/engine_cpu.json]

Interfaces, each from its experiment file: `torque` (experiments/lift_vic.toml: the law at
every 2 ms physics step, 0.1 s control period) and `admittance` (the thesis code's law,
experiments/precision_lift/code_vic.toml: the law once per control step, 0.2 s of move and 0.3
s of settle, 250 physics steps). For each batch, from the same states (a reset, then two
control steps of random actions, so the cubes are grasped and the arms moving):

- `c`:     `UR5Env.step` on the C engine (`env.engine = "mujoco"`) with random actions,
           `--control-steps` control steps per timed call (law, IK, physics, reward, resets);
- `raw`:   `mujoco.rollout` of the same worlds (each its own cube mass), the same number of
           physics steps in one call, the controls fixed at the states' own (the thread pool
           and models the engine uses: physics alone, no JAX, no law);
- `replay`: the same rollout replaying the controls the environment applied (its own motion),
           for the torque interface: the fair physics-only baseline for a moving arm;
- `mjx`:   `UR5Env.step` on MJX on the same CPU, one control step timed after the compiling
           call, at the batches of `--mjx-envs` (default 128). MJX runs a few hundred physics
           steps/s here, nearly whatever the batch (SPEC section 6: 335 at 32 worlds, 405 at
           128), and at 256 worlds it did not finish one step in 5 minutes (2026-12-15, every
           thread idle, MJX's raw step alone too). `c_over_mjx` is the C engine's rate at each
           batch over MJX's at its largest measured batch.

All rates are physics steps per second (environments x physics steps / wall time), best of 3
after a warm call, programs compiled first. `c_over_raw`, `c_over_replay` and `c_over_mjx` are
the ratios. Training (`--train`): the experiment's training program on the C engine at its own
batch, warm-up shortened so that every timed iteration does its TD3 updates: env steps/s and
physics steps/s over `--train-chunks` chunks (best chunk). Prints tables and writes JSON.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np
from _report import best_time, random_steps, write_json

from vicjax import config as vcfg
from vicjax import programs, rollouts, runner
from vicjax.env import UR5Env

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "torque": ROOT / "experiments" / "lift_vic.toml",
    "admittance": ROOT / "experiments" / "precision_lift" / "code_vic.toml",
}
TRAIN = {
    "lift_vic": ROOT / "experiments" / "lift_vic.toml",
    "precision_torque": ROOT / "experiments" / "precision_lift" / "torque_vic.toml",
}
WARM = 2  # control steps of random actions before the timed states


def _env(interface: str, n: int, engine: str):
    cfg = vcfg.load(CASES[interface], [f"env.num_envs={n}", f'env.engine="{engine}"'])
    spec, hyper = cfg.spec(), cfg.hyper()
    return UR5Env.create(spec.env), hyper.env


def _stepper(env, steps: int):
    return jax.jit(random_steps(env, steps))


def _start(env, params):
    s = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
    return jax.block_until_ready(_stepper(env, WARM)(s, jax.random.PRNGKey(1), params))


def measure(interface: str, n: int, control_steps: int) -> dict:
    env, params = _env(interface, n, "mujoco")
    substeps = env.cfg.substeps + env.cfg.settle_substeps
    physics = control_steps * substeps * n
    state = _start(env, params)
    step = _stepper(env, control_steps)
    t0 = time.perf_counter()
    jax.block_until_ready(step(state, jax.random.PRNGKey(2), params))
    compile_s = time.perf_counter() - t0
    t_c = best_time(step, state, jax.random.PRNGKey(2), params)

    worlds = env.engine.worlds
    args = [np.asarray(x) for x in (state.mass, state.data.qpos, state.data.qvel)]
    fixed = np.broadcast_to(
        np.asarray(state.data.ctrl)[:, None], (n, control_steps * substeps, worlds.nu)
    )
    t_raw = best_time(lambda: worlds.step(*args, fixed))
    row = {
        "interface": interface,
        "num_envs": n,
        "physics_steps_per_control_step": substeps,
        "control_steps_per_call": control_steps,
        "c_steps_per_s": physics / t_c,
        "raw_steps_per_s": physics / t_raw,
        "c_over_raw": t_raw / t_c,
        "c_compile_and_first_call_s": compile_s,
        "threads": worlds.nthread,
    }
    if interface == "torque":
        # the controls the law applied at every physics step, replayed in one rollout
        seen = []
        original = worlds.step

        def record(mass, qpos, qvel, ctrl):
            seen.append(np.array(ctrl))
            return original(mass, qpos, qvel, ctrl)

        worlds.step = record  # a program traced from now on calls it
        try:
            recorded = _stepper(env, control_steps)
            jax.block_until_ready(recorded(state, jax.random.PRNGKey(2), params))
        finally:
            del worlds.step
        ctrl = np.concatenate(seen, axis=1)
        t_replay = best_time(lambda: worlds.step(*args, ctrl))
        row.update(replay_steps_per_s=physics / t_replay, c_over_replay=t_replay / t_c)
    return row


def measure_mjx(interface: str, n: int) -> dict:
    env, params = _env(interface, n, "mjx")
    substeps = env.cfg.substeps + env.cfg.settle_substeps
    state = _start(env, params)
    step = _stepper(env, 1)
    t0 = time.perf_counter()
    jax.block_until_ready(step(state, jax.random.PRNGKey(2), params))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()  # one more call: MJX takes tens of seconds per call here
    jax.block_until_ready(step(state, jax.random.PRNGKey(2), params))
    return {
        "interface": interface,
        "num_envs": n,
        "mjx_steps_per_s": substeps * n / (time.perf_counter() - t0),
        "mjx_compile_and_first_call_s": compile_s,
    }


def measure_training(name: str, chunks: int) -> dict:
    cfg = vcfg.load(TRAIN[name], ['env.engine="mujoco"', "train.chunk=2"])
    n = cfg.env.num_envs
    cfg = vcfg.with_values(cfg, {"td3.warmup_steps": n})  # updates from the second iteration
    spec, hyper = cfg.spec(), cfg.hyper()
    k_init, _ = runner.run_keys(0)
    t0 = time.perf_counter()
    progs = programs.for_run(spec).compile(k_init, hyper)
    compile_s = time.perf_counter() - t0
    ts = progs.init(k_init, hyper)
    seconds = []
    for c in rollouts.chunks(progs, ts, hyper, 0, chunks + 1):
        seconds.append(c.seconds)
    best = min(seconds[1:])  # the first chunk holds the warm-up iteration
    substeps = spec.env.substeps + spec.env.settle_substeps
    return {
        "config": name,
        "num_envs": n,
        "updates_per_iteration": spec.updates_per_iteration,
        "batch_size": spec.batch_size,
        "env_steps_per_s": spec.chunk * n / best,
        "physics_steps_per_s": spec.chunk * n * substeps / best,
        "seconds_per_iteration": best / spec.chunk,
        "compile_s": compile_s,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--mjx-envs", type=int, nargs="*", default=[128])
    ap.add_argument("--interface", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--control-steps", type=int, default=4)
    ap.add_argument("--train", nargs="*", default=list(TRAIN), choices=list(TRAIN))
    ap.add_argument("--train-chunks", type=int, default=3)
    ap.add_argument("--out", default="results/bench/engine_cpu.json")
    args = ap.parse_args(argv)
    mjx = {}
    for interface in args.interface:
        for n in args.mjx_envs:
            m = measure_mjx(interface, n)
            mjx[interface] = m  # the largest batch measured counts
            print(f"MJX on this CPU, {interface}, {n} envs: {m['mjx_steps_per_s']:,.0f} physics "
                  f"steps/s (compile and first call {m['mjx_compile_and_first_call_s']:.0f} s)",
                  flush=True)  # fmt: skip
    rows = []
    print(
        f"{'interface':<11} {'envs':>5} | physics steps/s: {'C engine':>10} {'raw':>10} "
        f"{'replay':>10} | C/raw C/replay C/MJX",
        flush=True,
    )
    for interface in args.interface:
        for n in args.envs:
            r = measure(interface, n, args.control_steps)
            if interface in mjx:
                r["mjx_steps_per_s"] = mjx[interface]["mjx_steps_per_s"]
                r["mjx_num_envs"] = mjx[interface]["num_envs"]
                r["c_over_mjx"] = r["c_steps_per_s"] / r["mjx_steps_per_s"]
            rows.append(r)

            def f(k, fmt, r=r):
                return format(r[k], fmt) if k in r else "-"

            print(
                f"{interface:<11} {n:>5} | {f('c_steps_per_s', ',.0f'):>27} "
                f"{f('raw_steps_per_s', ',.0f'):>10} {f('replay_steps_per_s', ',.0f'):>10} | "
                f"{f('c_over_raw', '.2f'):>5} {f('c_over_replay', '.2f'):>8} "
                f"{f('c_over_mjx', ',.0f'):>5}",
                flush=True,
            )
    training = []
    for name in args.train:
        t = measure_training(name, args.train_chunks)
        training.append(t)
        print(
            f"train {name}: {t['num_envs']} envs, {t['env_steps_per_s']:,.0f} env steps/s "
            f"({t['physics_steps_per_s']:,.0f} physics steps/s, {t['seconds_per_iteration']:.2f} "
            f"s an iteration with {t['updates_per_iteration']} updates of {t['batch_size']}); "
            f"compiled in {t['compile_s']:.0f} s",
            flush=True,
        )
    threads = rows[0]["threads"] if rows else None
    write_json(args.out, rows=rows, mjx=list(mjx.values()), training=training, cpu_threads=threads)


if __name__ == "__main__":
    main()
