"""Wall-clock of 1, 8 and 64 vmapped sweep members on one device (issue: 64 members cost at
most 8x one member).

    python benchmarks/sweep_scaling.py [--config experiments/lift_vic.toml] [--members 1 8 64]
        [--envs-per-member 64] [--iterations 40] [--out results/bench/sweep_scaling.json]

Each size is one jitted, vmapped training program of that many members (seeds 0..M-1) built
by `vicjax.sweep` from the config with a small per-member batch (training length, envs per
member and updates per iteration from the flags). All programs compile first, side by side in
threads; then each trains alone, timed from its first chunk to its last (compile excluded,
reported apart). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

from _report import write_json

from vicjax import config as vcfg
from vicjax import sweep


def members_for(cfg: vcfg.Config, m: int) -> list[sweep.Member]:
    raw = vcfg.as_raw(cfg)
    raw["sweep"] = {"seeds": list(range(m))}
    return sweep.expand(vcfg.from_dict(raw))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="experiments/lift_vic.toml")
    ap.add_argument("--members", type=int, nargs="+", default=[1, 8, 64])
    ap.add_argument("--envs-per-member", type=int, default=64)
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--chunk", type=int, default=20)
    ap.add_argument("--updates", type=int, default=8)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--out", default="results/bench/sweep_scaling.json")
    args = ap.parse_args(argv)
    cfg = vcfg.load(
        args.config,
        [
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
    groups = [sweep.prepare(members_for(cfg, m)) for m in args.members]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(len(groups)) as pool:
        compiled = list(pool.map(sweep.compile_group, groups))
    print(f"compiled {len(groups)} programs in {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for m, g, c in zip(args.members, groups, compiled, strict=True):
        t1 = time.perf_counter()
        out = sweep.run_group(g, log=lambda *_: None, compiled=c)
        wall = time.perf_counter() - t1
        rows.append(
            {
                "members": m,
                "envs_per_member": args.envs_per_member,
                "iterations": args.iterations,
                "train_and_eval_s": wall,
                "compile_s": c.compile_s,
                "mean_success": sum(r[-1]["success_rate"] for r in out) / len(out),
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
    write_json(args.out, config=args.config, rows=rows)


if __name__ == "__main__":
    main()
