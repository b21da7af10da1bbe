"""Wall-clock until the deterministic policy first reaches a held (default) or success rate
(default 95%) over the config's mass range, for several seeds, including and excluding
compilation.

    python benchmarks/time_to_success.py [--config experiments/lift_vic.toml] [--seeds 0 1 2]
        [--target 0.95] [--metric held|success] [--max-iterations 400] [--chunk 10]
        [--set section.key=value ...] [--cache DIR] [--out results/bench/time_to_success.json]

One set of training programs (`vicjax.programs.for_run`, the ones `vicjax.train` runs) serves
every seed: seeds differ only in their keys, so it is compiled once, ahead of time
(`Programs.compile`: init, chunk and evaluate), and the compile time is measured apart. Each
seed then runs `rollouts.chunks`; after every chunk the greedy policy is evaluated with
`rollouts.evaluate` on `num_envs` fresh episodes (one per environment). Evaluation time is kept
off the training clock and reported apart. Per seed, the time excluding compile is its init
plus its chunks up to the first evaluation at or above the target; including compile adds the
compile time, as a fresh process would pay it for that seed alone. `--cache DIR` turns on
JAX's persistent compilation cache in DIR (every program cached, however fast it compiled):
run twice with the same DIR and the second run's compile_s shows what the cache saves.
Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import jax
from _report import write_json

from vicjax import config as vcfg
from vicjax import programs, rollouts, runner


def enable_cache(path: str) -> int:
    """Turns on the persistent compilation cache in `path`; returns its entries so far."""
    d = Path(path)
    d.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    return sum(1 for _ in d.iterdir())


def run_seed(
    progs, cfg: vcfg.Config, hyper, seed: int, target: float, max_chunks: int, metric: str
) -> dict:
    spec = progs.spec
    k_init, k_eval = runner.run_keys(seed)
    t0 = time.perf_counter()
    ts = jax.block_until_ready(progs.init(k_init, hyper))
    init_s = time.perf_counter() - t0
    chunk_s, evals, eval_s = [], [], 0.0
    reached = None
    for c in rollouts.chunks(progs, ts, hyper, 0, max_chunks):
        chunk_s.append(c.seconds)
        t1 = time.perf_counter()
        key = jax.random.fold_in(k_eval, c.index)
        sums = rollouts.evaluate(progs, c.state.td3.actor, hyper, key, spec.num_envs)
        ev = runner.eval_report(sums, cfg.env)
        eval_s += time.perf_counter() - t1
        evals.append(
            {
                "chunk": c.index,
                "env_steps": int(c.state.iteration) * spec.num_envs,
                "train_s": sum(chunk_s),
                "success_rate": ev["success_rate"],
                "success_by_mass": ev["success_by_mass"],
                "held_rate": ev["held_rate"],
                "held_by_mass": ev["held_by_mass"],
            }
        )
        if ev[f"{metric}_rate"] >= target:
            reached = c.index
            break
    return {
        "seed": seed,
        "init_s": init_s,
        "chunk_s": chunk_s,
        "eval_s": eval_s,
        "reached_chunk": reached,
        "evals": evals,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="experiments/lift_vic.toml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--target", type=float, default=0.95)
    ap.add_argument("--max-iterations", type=int, default=400)
    ap.add_argument("--chunk", type=int, default=10)
    ap.add_argument(
        "--metric",
        choices=["held", "success"],
        default="held",
        help="the rate that must reach --target: held (the cube still at the goal when the "
        "episode ends, the stricter) or success (the thesis's: it reached the goal once)",
    )
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--cache", default=None, metavar="DIR", help="persistent compilation cache")
    ap.add_argument("--out", default="results/bench/time_to_success.json")
    args = ap.parse_args(argv)
    cache_before = enable_cache(args.cache) if args.cache else None
    cfg = vcfg.load(args.config, [f"train.chunk={args.chunk}", *args.set])
    spec, hyper = cfg.spec(), cfg.hyper()
    k_init, _ = runner.run_keys(args.seeds[0])  # any seed: the keys' shapes are all it reads
    progs = programs.for_run(spec).compile(k_init, hyper)
    compile_s = progs.compile_s
    cached = f", cache {args.cache} held {cache_before} entries" if args.cache else ""
    print(f"compiled init, chunk and evaluate in {compile_s:.1f} s{cached}", flush=True)
    max_chunks = rollouts.n_chunks(spec, args.max_iterations)
    runs = [
        run_seed(progs, cfg, hyper, s, args.target, max_chunks, args.metric) for s in args.seeds
    ]
    later = [t for r in runs for t in r["chunk_s"][1:]] or [t for r in runs for t in r["chunk_s"]]
    steady = statistics.median(later)
    print(
        f"{'seed':>5} {'reached':>8} {'env steps':>10} {'s excl. compile':>16} "
        f"{'s incl. compile':>16} {'eval s':>7} {'success':>8} {'held':>6}"
    )
    for r in runs:
        excl = r["init_s"] + sum(r["chunk_s"])
        ok = r["reached_chunk"] is not None
        r["to_target_s_excluding_compile"] = excl if ok else None
        r["to_target_s_including_compile"] = excl + compile_s if ok else None
        last = r["evals"][-1]
        print(
            f"{r['seed']:>5} {str(ok):>8} {last['env_steps']:>10,} {excl:>16.1f} "
            f"{excl + compile_s:>16.1f} {r['eval_s']:>7.1f} {last['success_rate']:>8.3f} "
            f"{last['held_rate']:>6.3f}"
        )
    write_json(
        args.out,
        config=args.config,
        overrides=args.set,
        target=args.target,
        metric=args.metric,
        compile_s=compile_s,
        cache_dir=args.cache,
        cache_entries_before=cache_before,
        steady_chunk_s=steady,
        runs=runs,
    )


if __name__ == "__main__":
    main()
