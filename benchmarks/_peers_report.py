"""The peers comparison's table and figure, from the runs benchmarks/peers.py wrote
(results/peers/runs/*/run.json): `python benchmarks/peers.py report`.

Per trainer and setting, over its seeds: env steps/s, the wall clock and env steps at which
its curve first reaches the best constant's return (on the curve episodes: both judged on
the same 128), the final policy's return and held success on the judge's 1024 episodes with
the paired gain over the best constant and the per-mass oracle (each run's mean paired gain;
mean over seeds with a Student-t 95% CI over seeds, `vicjax.compare.over_seeds`). Writes
peers.json, table.md and curves.png (return and held against wall clock and env steps).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vicjax.compare import over_seeds

NAMES = {
    "vicjax_td3": "vicjax TD3",
    "sb3_td3": "SB3 TD3",
    "sbx_crossq": "SBX CrossQ",
    "rejax_td3": "rejax TD3",
    "brax_sac": "Brax SAC",
    "brax_ppo": "Brax PPO",
}
ORDER = tuple(NAMES)


def _reach(curve: list[dict], threshold: float, key: str):
    for point in curve:
        if point["reward"] >= threshold:
            return point[key]
    return None


def summarise(out: Path) -> dict:
    base = json.loads((out / "baselines.json").read_text())
    curve_best = float(np.mean(base["curve"]["best_constant"]["reward"]))
    judge_best = float(np.mean(base["judge"]["best_constant"]["reward"]))
    judge_oracle = float(np.mean(base["judge"]["oracle"]["reward"]))
    rows: dict[str, dict] = {}
    for path in sorted((out / "runs").glob("*/run.json")):
        r = json.loads(path.read_text())
        rows.setdefault(f"{r['trainer']}/{r['setting']}", []).append(r)
    table = {}
    for key in sorted(rows, key=lambda k: (ORDER.index(k.split("/")[0]), k.split("/")[1])):
        rs = sorted(rows[key], key=lambda r: r["seed"])
        g = [r["final"]["gain"] for r in rs]
        reach_s = [_reach(r["curve"], curve_best, "wall_s") for r in rs]
        reach_steps = [_reach(r["curve"], curve_best, "env_steps") for r in rs]
        table[key] = {
            "trainer": rs[0]["trainer"],
            "setting": rs[0]["setting"],
            "seeds": [r["seed"] for r in rs],
            "env_steps_per_s": float(np.mean([r["env_steps_per_s"] for r in rs])),
            "env_steps": float(np.mean([r["env_steps"] for r in rs])),
            "reach_best_constant_s": reach_s,
            "reach_best_constant_env_steps": reach_steps,
            "return": over_seeds([r["final"]["learned"]["reward"] for r in rs]),
            "held": over_seeds([r["final"]["learned"]["held"] for r in rs]),
            "gain_best_constant": over_seeds(
                [x["best_constant"]["reward"]["all"]["mean"] for x in g]
            ),
            "gain_oracle": over_seeds([x["oracle"]["reward"]["all"]["mean"] for x in g]),
            "per_seed_gain_best_constant": [x["best_constant"]["reward"]["all"] for x in g],
            "commands": [r["command"] for r in rs],
            "versions": rs[0]["versions"],
            "machine": rs[0]["machine"],
            "dates": sorted({r["date"] for r in rs}),
            "budget_s": rs[0]["budget_s"],
        }
    return {
        "baselines": {
            "judge_best_constant_return": judge_best,
            "judge_oracle_return": judge_oracle,
            "curve_best_constant_return": curve_best,
            "judge_random_return": float(np.mean(base["judge"]["random"]["reward"])),
            "judge_fixed_return": float(np.mean(base["judge"]["fixed"]["reward"])),
        },
        "rows": table,
        "runs": {k: [(r["seed"], r["curve"]) for r in v] for k, v in rows.items()},
    }


def _ci(x: dict, fmt: str = "{:+.1f}") -> str:
    if x["seeds"] < 2:
        return fmt.format(x["mean"]) + " (1 seed)"
    lo, hi = x["ci95"]
    return f"{fmt.format(x['mean'])} [{fmt.format(lo)}, {fmt.format(hi)}]"


def markdown(s: dict) -> str:
    b = s["baselines"]
    lines = [
        f"Judge: 1024 episodes of the study (best constant {b['judge_best_constant_return']:.1f}, "
        f"per-mass oracle {b['judge_oracle_return']:.1f}, fixed {b['judge_fixed_return']:.1f}, "
        f"random {b['judge_random_return']:.1f}); curve: 128 other episodes (best constant "
        f"{b['curve_best_constant_return']:.1f}).",
        "",
        "| trainer | setting | seeds | env steps/s | reaches best constant (s) | env steps then "
        "| final return | held | vs best constant | vs oracle |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in s["rows"].values():
        reach = ", ".join(
            "never" if x is None else f"{x:.0f}" for x in row["reach_best_constant_s"]
        )
        steps = ", ".join(
            "-" if x is None else f"{x / 1e3:.0f}k" for x in row["reach_best_constant_env_steps"]
        )
        lines.append(
            f"| {NAMES[row['trainer']]} | {row['setting']} | {len(row['seeds'])} | "
            f"{row['env_steps_per_s']:,.0f} | {reach} | {steps} | "
            f"{_ci(row['return'], '{:.1f}')} | {_ci(row['held'], '{:.3f}')} | "
            f"{_ci(row['gain_best_constant'])} | {_ci(row['gain_oracle'])} |"
        )
    return "\n".join(lines)


def figure(s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    colors = dict(zip(ORDER, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    best = s["baselines"]["curve_best_constant_return"]
    for key, runs in s["runs"].items():
        trainer, setting = key.split("/")
        style = "-" if setting == "suited" else ":"
        for i, (_, curve) in enumerate(sorted(runs)):
            wall = [p["wall_s"] / 60 for p in curve]
            steps = [p["env_steps"] for p in curve]
            label = f"{NAMES[trainer]} ({setting})" if i == 0 else None
            kw = dict(color=colors[trainer], ls=style, lw=1.4, alpha=0.85, label=label)
            axes[0, 0].plot(wall, [p["reward"] for p in curve], **kw)
            axes[0, 1].plot(steps, [p["reward"] for p in curve], **kw)
            axes[1, 0].plot(wall, [p["held"] for p in curve], **kw)
            axes[1, 1].plot(steps, [p["held"] for p in curve], **kw)
    for ax in axes[0]:
        ax.axhline(best, color="k", lw=0.8, ls="--", label="best constant")
        ax.set_ylim(max(-400, ax.get_ylim()[0]), None)
        ax.set_ylabel("return (128 curve episodes)")
    for ax in axes[1]:
        ax.set_ylabel("held success")
        ax.set_ylim(-0.02, 1.02)
    for ax in axes[:, 0]:
        ax.set_xlabel("wall clock (min, compilation included)")
    for ax in axes[:, 1]:
        ax.set_xlabel("env steps")
        ax.set_xscale("log")
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.suptitle("The precision lift (torque, rich_error, 1-4 kg), C MuJoCo, 2-core CPU: "
                 "every trainer on the same 15 min")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(out: Path) -> dict:
    s = summarise(out)
    (out / "peers.json").write_text(
        json.dumps({k: v for k, v in s.items() if k != "runs"}, indent=1) + "\n"
    )
    md = markdown(s)
    (out / "table.md").write_text(md + "\n")
    figure(s, out / "curves.png")
    print(md)
    print(f"wrote {out / 'peers.json'}, {out / 'table.md'}, {out / 'curves.png'}")
    return s
