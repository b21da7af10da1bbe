"""Wall-clock until the deterministic policy first reaches a success rate (default 95%) over
the config's mass range, for several seeds, including and excluding compilation.

    python benchmarks/time_to_success.py [--config experiments/lift_vic.toml] [--seeds 0 1 2]
        [--target 0.95] [--max-iterations 400] [--chunk 10] [--set section.key=value ...]
        [--out results/bench/time_to_success.json]

One training program (`vicjax.train`'s) serves every seed: seeds differ only in their keys, so
it compiles once, on the first seed's first chunk. After every chunk the greedy policy is
evaluated on `num_envs` fresh episodes (one per environment) with the same compiled chunk,
learning off; evaluation time is kept off the training clock and reported apart. Compile time
is the first chunk's wall-clock minus the median of the later chunks'. Prints a table and
writes JSON.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
from _report import write_json

from vicjax import config as vcfg
from vicjax.train import Programs
from vicjax.trainer import make_trainer


def run_seed(progs: Programs, hyper, seed: int, target: float, max_chunks: int) -> dict:
    tr = progs.trainer
    k_init, k_eval = jax.random.split(jax.random.PRNGKey(seed))
    t0 = time.perf_counter()
    ts = jax.block_until_ready(progs.init(k_init, hyper))
    init_s = time.perf_counter() - t0
    chunk_s, evals, eval_s = [], [], 0.0
    reached = None
    for c in range(max_chunks):
        t1 = time.perf_counter()
        ts, _ = progs.chunk(ts, hyper, True)
        jax.block_until_ready(ts)
        chunk_s.append(time.perf_counter() - t1)
        t2 = time.perf_counter()
        ev = progs.evaluate(ts, hyper, jax.random.fold_in(k_eval, c), tr.num_envs)
        eval_s += time.perf_counter() - t2
        evals.append(
            {
                "chunk": c,
                "env_steps": int(ts.iteration) * tr.num_envs,
                "train_s": sum(chunk_s),
                "success_rate": ev["success_rate"],
                "success_by_mass": ev["success_by_mass"],
            }
        )
        if ev["success_rate"] >= target:
            reached = c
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
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default="results/bench/time_to_success.json")
    args = ap.parse_args(argv)
    cfg = vcfg.load(args.config, [f"train.chunk={args.chunk}", *args.set])
    trainer = make_trainer(cfg)
    progs = Programs(trainer)
    hyper = trainer.hyper()
    max_chunks = -(-args.max_iterations // args.chunk)
    runs = [run_seed(progs, hyper, s, args.target, max_chunks) for s in args.seeds]
    later = [t for r in runs for t in r["chunk_s"][1:]] or runs[0]["chunk_s"]
    steady = statistics.median(later)
    compile_s = max(0.0, runs[0]["chunk_s"][0] - steady)
    print(f"compile ~{compile_s:.1f} s (first chunk minus the median chunk, {steady:.2f} s)")
    print(
        f"{'seed':>5} {'reached':>8} {'env steps':>10} {'s excl. compile':>16} "
        f"{'s incl. compile':>16} {'success':>8}"
    )
    for i, r in enumerate(runs):
        train = sum(r["chunk_s"]) - (compile_s if i == 0 else 0.0)
        r["to_target_s_excluding_compile"] = train if r["reached_chunk"] is not None else None
        r["to_target_s_including_compile"] = (
            train + compile_s + r["init_s"] if r["reached_chunk"] is not None else None
        )
        last = r["evals"][-1]
        print(
            f"{r['seed']:>5} {str(r['reached_chunk'] is not None):>8} {last['env_steps']:>10,} "
            f"{train:>16.1f} {train + compile_s + r['init_s']:>16.1f} "
            f"{last['success_rate']:>8.3f}"
        )
    write_json(
        args.out,
        config=args.config,
        overrides=args.set,
        target=args.target,
        compile_s=compile_s,
        steady_chunk_s=steady,
        runs=runs,
    )


if __name__ == "__main__":
    main()
