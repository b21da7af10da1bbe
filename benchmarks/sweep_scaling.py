"""Wall-clock of 1, 8 and 64 vmapped sweep members on one device (issue: 64 members cost at
most 8x one member).

    python benchmarks/sweep_scaling.py [--config experiments/lift_vic.toml] [--members 1 8 64]
        [--envs-per-member 64] [--iterations 40] [--chunk 20] [--updates 8] [--batch 256]
        [--set section.key=value ...] [--out results/bench/sweep_scaling.json]

Each size is one jitted training program that vmaps that many members (seeds 0..M-1, their
keys and `Hyper` stacked) as `vicjax.sweep` runs them: `programs.Programs(trainer,
members=True)` over the config with a small per-member batch (training length, envs per member
and updates per iteration from the flags; `--set` overrides apply first). All programs compile
ahead of time first (`Programs.compile`), side by side in threads; then each size trains alone
through `rollouts.chunks` and ends with `rollouts.evaluate` of every member, timed from its init
to its evaluation's end (compile excluded, reported apart). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
from _report import write_json

from vicjax import config as vcfg
from vicjax import programs, rollouts, runner
from vicjax.trainer import Hyper, make_trainer


@dataclasses.dataclass
class Size:
    """One sweep size: its vmapped programs and the members' stacked keys and Hyper."""

    members: int
    progs: programs.Programs
    hyper: Hyper
    keys: jax.Array
    eval_keys: jax.Array


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


def make_size(cfg: vcfg.Config, m: int) -> Size:
    members = [vcfg.with_values(cfg, {"train.seed": s}) for s in range(m)]
    keys = [runner.run_keys(c.train.seed) for c in members]
    return Size(
        members=m,
        progs=programs.Programs(make_trainer(cfg.spec()), members=True),
        hyper=_stack([c.hyper() for c in members]),
        keys=jnp.stack([k for k, _ in keys]),
        eval_keys=jnp.stack([k for _, k in keys]),
    )


def train_and_eval(s: Size, progs: programs.Programs, cfg: vcfg.Config) -> dict:
    total = rollouts.n_chunks(progs.spec, cfg.train.iterations)
    ts = progs.init(s.keys, s.hyper)
    last = None
    for c in rollouts.chunks(progs, ts, s.hyper, 0, total):
        ts, last = c.state, c.stats
    sums = rollouts.evaluate(progs, ts.td3.actor, s.hyper, s.eval_keys, cfg.train.eval_episodes)
    train = [runner.summarise(runner.member(last, i))["success_rate"] for i in range(s.members)]
    evals = [runner.summarise(runner.member(sums, i))["success_rate"] for i in range(s.members)]
    return {"mean_success": _nanmean(train), "mean_eval_success": _nanmean(evals)}


def _nanmean(xs):
    xs = [x for x in xs if math.isfinite(x)]
    return sum(xs) / len(xs) if xs else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="experiments/lift_vic.toml")
    ap.add_argument("--members", type=int, nargs="+", default=[1, 8, 64])
    ap.add_argument("--envs-per-member", type=int, default=64)
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--chunk", type=int, default=20)
    ap.add_argument("--updates", type=int, default=8)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default="results/bench/sweep_scaling.json")
    args = ap.parse_args(argv)
    cfg = vcfg.load(
        args.config,
        [
            *args.set,
            f"env.num_envs={args.envs_per_member}",
            f"train.iterations={args.iterations}",
            f"train.chunk={args.chunk}",
            f"td3.updates_per_iteration={args.updates}",
            f"td3.batch_size={args.batch}",
            "td3.buffer_size=100000",
            f"td3.warmup_steps={args.envs_per_member * 2}",
            f"train.eval_episodes={args.envs_per_member}",
        ],
    )
    sizes = [make_size(cfg, m) for m in args.members]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(len(sizes)) as pool:
        compiled = list(pool.map(lambda s: s.progs.compile(s.keys, s.hyper), sizes))
    print(f"compiled {len(sizes)} programs in {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for s, c in zip(sizes, compiled, strict=True):
        t1 = time.perf_counter()
        out = train_and_eval(s, c, cfg)
        wall = time.perf_counter() - t1
        rows.append(
            {
                "members": s.members,
                "envs_per_member": args.envs_per_member,
                "iterations": args.iterations,
                "train_and_eval_s": wall,
                "compile_s": c.compile_s,
                **out,
            }
        )
    base = rows[0]["train_and_eval_s"]
    print(f"{'members':>8} {'wall s':>8} {'x one member':>13} {'compile s':>10}")
    for r in rows:
        r["ratio_to_first"] = r["train_and_eval_s"] / base
        print(
            f"{r['members']:>8} {r['train_and_eval_s']:>8.1f} {r['ratio_to_first']:>13.2f} "
            f"{r['compile_s']:>10.1f}"
        )
    write_json(args.out, config=args.config, overrides=args.set, rows=rows)


if __name__ == "__main__":
    main()
