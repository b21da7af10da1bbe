"""Raw `mjx.step` physics throughput of the lift scene against the physics throughput inside
`python -m vicjax.train`'s jitted chunks (environments stepping, replay writes and TD3 updates
together), at the config's batch size and larger, in one run on one device.

    python benchmarks/train_throughput.py [--config experiments/lift_vic.toml]
        [--envs 4096 16384] [--chunk 5] [--out results/bench/train_throughput.json]

Raw: `jax.vmap(mjx.step)` scanned over as many physics steps as one training chunk makes, from
the training state's own environment data, fixed controls. Train: one chunk of the training
program after its warm-up iterations (so every iteration does its TD3 updates), best of 3.
Also reports the device's peak memory after each size (memory per environment is that peak
over the batch; it includes the replay buffer). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import time

import jax
from _report import write_json

from vicjax import config as vcfg
from vicjax._mjx import mjx
from vicjax.train import Programs
from vicjax.trainer import make_trainer


def _best(fn, *args, repeats=3):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best, out


def measure(cfg: vcfg.Config) -> dict:
    trainer = make_trainer(cfg)
    progs = Programs(trainer)
    hyper = trainer.hyper()
    n, substeps = trainer.num_envs, trainer.env.cfg.substeps
    steps = cfg.train.chunk * substeps
    ts = progs.init(jax.random.PRNGKey(0), hyper)
    data = jax.tree.map(lambda x: x.copy(), ts.env.data)
    m = trainer.env.robot.model

    @jax.jit
    def raw(d):
        def body(dd, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(m, dd), None

        return jax.lax.scan(body, d, None, length=steps)[0]

    t0 = time.perf_counter()
    jax.block_until_ready(raw(data))
    raw_compile = time.perf_counter() - t0
    t_raw, _ = _best(raw, data)

    t0 = time.perf_counter()
    ts, _ = progs.chunk(ts, hyper, True)  # compiles; covers the warm-up iterations
    jax.block_until_ready(ts)
    train_compile = time.perf_counter() - t0
    best = float("inf")
    updates = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        ts, stats = progs.chunk(ts, hyper, True)
        jax.block_until_ready(ts)
        best = min(best, time.perf_counter() - t0)
        updates = float(stats.updates)
    mem = jax.devices()[0].memory_stats() or {}
    peak = mem.get("peak_bytes_in_use", float("nan"))
    physics = cfg.train.chunk * n * substeps
    return {
        "num_envs": n,
        "substeps": substeps,
        "chunk_iterations": cfg.train.chunk,
        "updates_per_chunk": updates,
        "raw_steps_per_s": physics / t_raw,
        "train_steps_per_s": physics / best,
        "ratio": t_raw / best,
        "env_steps_per_s_in_training": cfg.train.chunk * n / best,
        "raw_compile_s": raw_compile,
        "train_compile_s": train_compile,
        "peak_bytes": peak,
        "peak_bytes_per_env": peak / n,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="experiments/lift_vic.toml")
    ap.add_argument("--envs", type=int, nargs="+", default=[4096, 16384])
    ap.add_argument("--chunk", type=int, default=5)
    ap.add_argument("--out", default="results/bench/train_throughput.json")
    args = ap.parse_args(argv)
    rows = []
    print(
        f"{'envs':>6} {'raw steps/s':>13} {'train steps/s':>14} {'train/raw':>10} "
        f"{'env steps/s':>12} {'peak GiB':>9} {'KiB/env':>8}",
        flush=True,
    )
    for n in args.envs:
        cfg = vcfg.load(
            args.config,
            [f"env.num_envs={n}", f"train.chunk={args.chunk}", f"td3.warmup_steps={n}"],
        )
        r = measure(cfg)
        rows.append(r)
        print(
            f"{n:>6} {r['raw_steps_per_s']:>13,.0f} {r['train_steps_per_s']:>14,.0f} "
            f"{r['ratio']:>10.2f} {r['env_steps_per_s_in_training']:>12,.0f} "
            f"{r['peak_bytes'] / 2**30:>9.2f} {r['peak_bytes_per_env'] / 1024:>8.1f}",
            flush=True,
        )
    write_json(args.out, config=args.config, rows=rows)


if __name__ == "__main__":
    main()
