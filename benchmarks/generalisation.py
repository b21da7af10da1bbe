"""A study's members on episodes they never trained on (issue 32's generalisation): exact
masses inside the training range, masses outside it, and a goal they never saw, each against
the study's best constant (and the verdict's searched constant and schedule, where its
`search.json` has them) on the same episodes, paired per episode.

    python benchmarks/generalisation.py results/precision_lift/try_error_obs \\
        [--verdict results/precision_lift/verdict] [--episodes 256] \\
        [--out results/precision_lift/generalisation]

Every case draws its episodes from one key drawn for this script (GENERALISATION_SEED, used
for no choice of any baseline or observation), so the cases differ only in what they set:
the starts are the same in every case, and the goals too where the goal is not the case.
A case is a set of `[env]` values applied to the study's config and to every member's, as
`python -m vicjax.evaluate RUN --set env.KEY=VALUE` applies them (so a field of the policy's
contract is refused the same way). Mass cases share one compiled program (the mass is
traced); a goal case compiles its own. Writes generalisation.json (per case: the baselines'
means, each member's paired gain over each baseline with its CI, and over seeds) and
generalisation.md (a table), and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from _report import write_json

from vicjax import config as vcfg
from vicjax import verdict

GENERALISATION_SEED = 32_004  # drawn for issue 32's generalisation cases

CASES = {
    "1-4 kg (trained)": {},
    "1.0 kg": {"env.mass_range": [1.0, 1.0]},
    "4.0 kg": {"env.mass_range": [4.0, 4.0]},
    "0.5 kg (outside)": {"env.mass_range": [0.5, 0.5]},
    "5.0 kg (outside)": {"env.mass_range": [5.0, 5.0]},
    "random goal, 1-4 kg": {"env.goal": "random"},
}


def baselines_of(study: Path, verdict_dir: Path | None) -> dict:
    """name -> (S, 3) stiffness (N/m): the study's grid constant, and the verdict's searched
    constant and schedule once its search has chosen them."""
    grid = json.loads((study / "comparison_000.json").read_text())["best_constant"]
    out = {"grid_constant": np.asarray(grid["stiffness_n_per_m"], np.float64).reshape(1, 3)}
    found = verdict_dir / "search.json" if verdict_dir else None
    if found is not None and found.exists():
        chosen = json.loads(found.read_text())
        for name in ("constant", "schedule"):
            if name in chosen:
                k = np.asarray(chosen[name]["stiffness_n_per_m"], np.float64).reshape(-1, 3)
                out[f"searched_{name}"] = k
    return out


def run_case(cfg, dirs, case: dict, n: int, bases: dict) -> dict:
    cfg_case = vcfg.with_values(cfg, case)  # (verdict.episodes sizes its batch to n)
    eps = verdict.episodes(cfg_case, GENERALISATION_SEED, n)
    outs = {name: eps.outcomes(k) for name, k in bases.items()}
    mass = outs["grid_constant"]["mass"]
    members = verdict.judge_members(dirs, eps, mass, case)
    base = {k: {m: v[m] for m in ("reward", "held", "success")} for k, v in outs.items()}
    s = verdict.summary(members, base, mass)
    return {
        "set": case,
        "mass_kg": [float(mass.min()), float(mass.max())],
        "baselines": {
            k: {m: float(np.mean(v[m])) for m in ("reward", "held", "success")}
            for k, v in base.items()
        },
        "learned": s["learned"],
        "over_seeds": s["over_seeds"],
        "members": [
            {
                "seed": p["seed"],
                "dir": p["dir"],
                "learned": p["learned"],
                "gain": {b: {m: p["gain"][b][m]["all"] for m in ("reward", "held")} for b in base},
            }
            for p in s["members"]
        ],
    }


def table(res: dict) -> str:
    names = list(next(iter(res["cases"].values()))["baselines"])
    lines = [
        f"{res['episodes']} episodes a case (key {GENERALISATION_SEED}), {res['members']} "
        f"members; gains paired per episode, then a t-interval over the seeds' means.",
        "",
        "| case | learned return | held | "
        + " | ".join(f"{b} return | learned minus {b}" for b in names)
        + " |",
        "|---|---|---|" + "---|---|" * len(names),
    ]
    for case, c in res["cases"].items():
        ln = c["learned"]
        cells = [f"{ln['reward']['mean']:.1f}", f"{ln['held']['mean']:.3f}"]
        for b in names:
            g = c["over_seeds"][b]["reward"]
            cells += [
                f"{c['baselines'][b]['reward']:.1f} (held {c['baselines'][b]['held']:.3f})",
                f"{g['mean']:+.1f} [{g['ci95'][0]:+.1f}, {g['ci95'][1]:+.1f}] "
                f"({c['over_seeds'][b]['seeds_above']} seeds above)",
            ]
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", type=Path)
    ap.add_argument("--verdict", type=Path, default=None, help="the verdict's folder")
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--case", action="append", default=None, choices=list(CASES),
                    help="run these cases only (default: all)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.episodes < 1:
        print("--episodes must be >= 1", file=sys.stderr)
        return 2
    out = args.out or args.study / "generalisation"
    try:
        cfg = vcfg.load(args.study / "config.toml")
    except vcfg.ConfigError as e:
        print(f"{args.study}: {e}", file=sys.stderr)
        return 2
    dirs = verdict.member_dirs(args.study, [])
    bases = baselines_of(args.study, args.verdict)
    t0 = time.perf_counter()
    cases = {}
    for name in args.case or list(CASES):
        t = time.perf_counter()
        cases[name] = run_case(cfg, dirs, CASES[name], args.episodes, bases)
        cases[name]["seconds"] = time.perf_counter() - t
        print(f"  {name}: {cases[name]['seconds']:.0f} s", flush=True)
    res = {
        "command": "python benchmarks/generalisation.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "engine": cfg.env.engine,
        "mujoco": mujoco.__version__,
        "episodes": args.episodes,
        "members": len(dirs),
        "baseline_stiffness_n_per_m": {k: v.tolist() for k, v in bases.items()},
        "cases": cases,
        "seconds": time.perf_counter() - t0,
    }
    write_json(out / "generalisation.json", **res)
    md = table(res)
    (out / "generalisation.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
