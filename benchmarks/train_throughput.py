"""Raw `mjx.step` physics throughput of the lift scene against the physics throughput inside
`python -m vicjax.train`'s jitted chunks (environments stepping, replay writes and TD3 updates
together), at the config's batch size and larger, in one run on one device.

    python benchmarks/train_throughput.py [--config experiments/lift_vic.toml]
        [--envs 4096 16384] [--chunk 5] [--repeats 3] [--set section.key=value ...]
        [--out results/bench/train_throughput.json]

Train: the training programs of `vicjax.programs.for_run` (the ones `vicjax.train` runs),
compiled ahead of time (`Programs.compile`, so compile time is reported apart: init, chunk and
evaluate together); `rollouts.chunks` runs the chunks that cover the warm-up iterations (and the
first replay batch), then `--repeats` timed chunks in which every iteration does its TD3
updates; the best of them counts. Raw: `jax.vmap(mjx.step)` of the same scene at the same
batch, scanned over as many physics steps as one training chunk makes, from the training
state's own environment data, fixed controls, compiled ahead of time too, best of `--repeats`.
Also reports the device's peak memory after each size where the backend reports it
(`memory_stats()["peak_bytes_in_use"]`; null on CPU): memory per environment is that peak over
the batch and includes the replay buffer. Peaks are never reset, so give --envs in ascending
order. `--set` overrides apply before the script's own (num_envs, chunk, warm-up steps).
Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import math
import time

import jax
from _report import write_json

from vicjax import config as vcfg
from vicjax import programs, rollouts, runner
from vicjax._mjx import mjx


def _best(fn, *args, repeats=3):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best, out


def warm_chunks(spec) -> int:
    """Chunks until every iteration updates: past the warm-up iterations, and the replay
    holding one batch (iteration i updates once (i + 1) * num_envs >= batch_size)."""
    first = max(spec.warmup_iterations, math.ceil(spec.batch_size / spec.num_envs) - 1)
    return math.ceil(first / spec.chunk)


def peak_bytes():
    """The device's peak memory in use so far, or None where the backend does not say."""
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def measure(cfg: vcfg.Config, repeats: int) -> dict:
    spec, hyper = cfg.spec(), cfg.hyper()
    k_init, _ = runner.run_keys(cfg.train.seed)
    progs = programs.for_run(spec).compile(k_init, hyper)
    env = progs.trainer.env
    n, substeps = spec.num_envs, env.cfg.substeps
    steps = spec.chunk * substeps

    def raw(s):
        m, d, axes = env.engine.batch(s.mass, s.data)

        def body(dd, _):
            return jax.vmap(mjx.step, in_axes=(axes, 0))(m, dd), None

        return jax.lax.scan(body, d, None, length=steps)[0]

    ts = progs.init(k_init, hyper)
    data = jax.tree.map(lambda x: x.copy(), ts.env)  # the chunks donate ts
    t0 = time.perf_counter()
    raw_c = jax.jit(raw).lower(data).compile()
    raw_compile = time.perf_counter() - t0
    t_raw, _ = _best(raw_c, data, repeats=repeats)
    del data

    warm = warm_chunks(spec)
    best, updates = float("inf"), []
    for c in rollouts.chunks(progs, ts, hyper, 0, warm + repeats):
        if c.index >= warm:
            best = min(best, c.seconds)
            updates.append(float(c.stats.learner.updates))
    peak = peak_bytes()
    physics = spec.chunk * n * substeps
    return {
        "num_envs": n,
        "substeps": substeps,
        "chunk_iterations": spec.chunk,
        "warm_chunks": warm,
        "timed_chunks": repeats,
        "updates_per_chunk": updates,
        "raw_steps_per_s": physics / t_raw,
        "train_steps_per_s": physics / best,
        "ratio": t_raw / best,
        "env_steps_per_s_in_training": spec.chunk * n / best,
        "raw_compile_s": raw_compile,
        "train_compile_s": progs.compile_s,
        "peak_bytes": peak,
        "peak_bytes_per_env": None if peak is None else peak / n,
    }


def _fmt(x, scale, width):
    return f"{'n/a':>{width}}" if x is None else f"{x / scale:>{width}.2f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="experiments/lift_vic.toml")
    ap.add_argument("--envs", type=int, nargs="+", default=[4096, 16384])
    ap.add_argument("--chunk", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3, help="timed chunks (and raw calls)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default="results/bench/train_throughput.json")
    args = ap.parse_args(argv)
    rows = []
    print(
        f"{'envs':>6} {'raw steps/s':>13} {'train steps/s':>14} {'train/raw':>10} "
        f"{'env steps/s':>12} {'compile raw/train s':>20} {'peak GiB':>9} {'KiB/env':>8}",
        flush=True,
    )
    for n in args.envs:
        cfg = vcfg.load(
            args.config,
            [*args.set, f"env.num_envs={n}", f"train.chunk={args.chunk}", f"td3.warmup_steps={n}"],
        )
        r = measure(cfg, args.repeats)
        rows.append(r)
        compile_s = f"{r['raw_compile_s']:.1f}/{r['train_compile_s']:.1f}"
        print(
            f"{n:>6} {r['raw_steps_per_s']:>13,.0f} {r['train_steps_per_s']:>14,.0f} "
            f"{r['ratio']:>10.2f} {r['env_steps_per_s_in_training']:>12,.0f} "
            f"{compile_s:>20} {_fmt(r['peak_bytes'], 2**30, 9)} "
            f"{_fmt(r['peak_bytes_per_env'], 1024, 8)}",
            flush=True,
        )
    write_json(args.out, config=args.config, overrides=args.set, rows=rows)


if __name__ == "__main__":
    main()
