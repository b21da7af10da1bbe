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
from vicjax.stats import paired_gain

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
            # per seed: wall-clock figures compare only within one CPU model
            "machines": [r["machine"] for r in rs],
            "dates": sorted({r["date"] for r in rs}),
            "budget_s": rs[0]["budget_s"],
            "train_wall_s": [r["train_wall_s"] for r in rs],
        }
    return {
        "baselines": {
            "judge_best_constant_return": judge_best,
            "judge_oracle_return": judge_oracle,
            "curve_best_constant_return": curve_best,
            "judge_random_return": float(np.mean(base["judge"]["random"]["reward"])),
            "judge_fixed_return": float(np.mean(base["judge"]["fixed"]["reward"])),
            "curve_episodes": len(base["curve"]["best_constant"]["reward"]),
            "engine": base.get("engine", "mujoco"),
            "machine": base.get("machine", ""),
        },
        "rows": table,
        "runs": {k: [(r["seed"], r["curve"]) for r in v] for k, v in rows.items()},
        "records": {k: [(r["seed"], r) for r in v] for k, v in rows.items()},
    }


AT_FRACTION = (1 / 15, 2 / 15, 1 / 3, 2 / 3, 1.0)  # of the budget: 1, 2, 5, 10, 15 min of 900 s


def at_times(budget_s: float) -> list[tuple[str, float]]:
    """The equal-wall-clock table's columns: (label, seconds), minutes for a CPU budget and
    seconds for a GPU's short one."""
    out = []
    for f in AT_FRACTION:
        t = budget_s * f
        out.append((f"{t / 60:g} min" if budget_s >= 600 else f"{t:.0f} s", t))
    return out


def main_setting(rows: dict) -> str:
    """vicjax's row the aims compare: its GPU setting where the runs are MJX's, else suited."""
    return "gpu" if "vicjax_td3/gpu" in rows and "vicjax_td3/suited" not in rows else "suited"


def at_wall(curve: list[dict], seconds: float):
    """The curve's return at `seconds` of wall clock: its last snapshot taken by then (None
    before the first); snapshots are the policies a user would have had at that time."""
    taken = [p for p in curve if p["wall_s"] <= seconds + 1e-6]
    return taken[-1]["reward"] if taken else None


def difference(a, b) -> dict:
    """mean(a) - mean(b) over seeds with a Welch 95% CI; with one seed on a side that side's
    spread is unknown and the CI is the other side's alone (`spread_of` says whose)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = float(a.mean() - b.mean())
    va = a.var(ddof=1) / a.size if a.size > 1 else 0.0
    vb = b.var(ddof=1) / b.size if b.size > 1 else 0.0
    parts = [(v, n) for v, n in ((va, a.size), (vb, b.size)) if n > 1]
    if not parts:
        return {"mean": d, "ci95": [float("nan")] * 2, "spread_of": "none"}
    se2 = va + vb
    df = se2**2 / sum(v**2 / (n - 1) for v, n in parts) if se2 > 0 else 1e9
    from scipy import stats

    half = float(stats.t.ppf(0.975, df) * np.sqrt(se2))
    who = "both" if len(parts) == 2 else ("vicjax" if a.size > 1 else "peer")
    return {"mean": d, "ci95": [d - half, d + half], "spread_of": who, "df": float(df)}


def aims(s: dict, runs: dict) -> dict:
    """The issue's aims, from the rows: (1) vicjax's wall clock to the best constant's return
    against the fastest peer's (means over seeds, runs that never reach it left out and
    counted); (2) vicjax's final return against each peer's better setting, over seeds."""
    rows = s["rows"]
    mine_key = f"vicjax_td3/{main_setting(rows)}"
    mine = rows.get(mine_key)
    if mine is None:
        return {}

    def reach(row):
        got = [x for x in row["reach_best_constant_s"] if x is not None]
        return (float(np.mean(got)) if got else None), len(row["seeds"]) - len(got)

    peers = {k: r for k, r in rows.items() if r["trainer"] != "vicjax_td3"}
    reached = {k: reach(r) for k, r in peers.items()}
    fastest = min((k for k in reached if reached[k][0] is not None),
                  key=lambda k: reached[k][0], default=None)  # fmt: skip
    own, own_never = reach(mine)
    out = {"reach": {"vicjax_s": own, "vicjax_never": own_never, "fastest_peer": fastest,
                     "fastest_peer_s": reached[fastest][0] if fastest else None}}  # fmt: skip
    if fastest and own is not None:
        out["reach"]["ratio"] = own / reached[fastest][0]
        out["reach"]["met"] = bool(out["reach"]["ratio"] <= 0.2)
    final = {}
    vic = [r["final"]["learned"]["reward"] for _, r in sorted(runs[mine_key])]
    by_trainer: dict[str, str] = {}
    for k, r in peers.items():  # each peer's better setting: the higher mean final return
        t = r["trainer"]
        if t not in by_trainer or r["return"]["mean"] > rows[by_trainer[t]]["return"]["mean"]:
            by_trainer[t] = k
    for t, k in by_trainer.items():
        theirs = [r["final"]["learned"]["reward"] for _, r in sorted(runs[k])]
        d = difference(vic, theirs)
        if d["spread_of"] == "none":  # one seed a side: the episodes' spread, paired (the
            # same judge's episodes), says nothing of the seed's; named so in the table
            ep = paired_gain(runs[mine_key][0][1]["per_episode"]["reward"],
                             runs[k][0][1]["per_episode"]["reward"])  # fmt: skip
            d.update(ci95=ep["ci95"], spread_of="one seed each: the episodes'")
        d["met"] = bool(d["mean"] >= 0.0)
        d["setting"] = rows[k]["setting"]
        final[t] = d
    out["final_return"] = final
    at = {}
    times = at_times(mine["budget_s"])
    for k in rows:
        rs = sorted(runs[k])
        at[k] = {label: over_seeds([at_wall(r["curve"], t) for _, r in rs])
                 if all(at_wall(r["curve"], t) is not None for _, r in rs) else None
                 for label, t in times}  # fmt: skip
    out["return_at_wall"] = at
    return out


def _ci(x: dict, fmt: str = "{:+.1f}") -> str:
    if x["seeds"] < 2:
        return fmt.format(x["mean"]) + " (1 seed)"
    lo, hi = x["ci95"]
    return f"{fmt.format(x['mean'])} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _cpu(machine: str) -> str:
    """'2-core CPU (AMD EPYC)' -> 'AMD EPYC'; a GPU machine by its card."""
    if machine.startswith("NVIDIA"):
        return machine.split(",")[0]
    return machine.split("(", 1)[1].rstrip(")") if "(" in machine else machine


def _seeds(row: dict) -> str:
    """The row's seeds with the CPU each ran on: 's0, s1 Intel Xeon; s2 AMD EPYC'."""
    by: dict[str, list[str]] = {}
    for seed, m in zip(row["seeds"], row["machines"], strict=True):
        by.setdefault(_cpu(m), []).append(f"s{seed}")
    return "; ".join(f"{', '.join(v)} {k}" for k, v in by.items())


def markdown(s: dict) -> str:
    b = s["baselines"]
    lines = [
        f"Judge: 1024 episodes of the study (best constant {b['judge_best_constant_return']:.1f}, "
        f"per-mass oracle {b['judge_oracle_return']:.1f}, fixed {b['judge_fixed_return']:.1f}, "
        f"random {b['judge_random_return']:.1f}); curve: {b['curve_episodes']} other episodes "
        "(best constant "
        f"{b['curve_best_constant_return']:.1f}).",
        "",
        "| trainer | setting | seeds (machine) | env steps/s | reaches best constant (s) | "
        "env steps then | final return | held | vs best constant | vs oracle |",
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
            f"| {NAMES[row['trainer']]} | {row['setting']} | {_seeds(row)} | "
            f"{row['env_steps_per_s']:,.0f} | {reach} | {steps} | "
            f"{_ci(row['return'], '{:.1f}')} | {_ci(row['held'], '{:.3f}')} | "
            f"{_ci(row['gain_best_constant'])} | {_ci(row['gain_oracle'])} |"
        )
    over = [(row, w) for row in s["rows"].values() for w in row["train_wall_s"]
            if w > 1.05 * row["budget_s"]]  # fmt: skip
    if over:
        lines += [
            "",
            "Over budget (the library looks at the clock only between its own pieces of training):",
        ] + [  # fmt: skip
            f"- {NAMES[row['trainer']]} ({row['setting']}) trained {w:.0f} s of a "
            f"{row['budget_s']:.0f}-s budget"
            for row, w in over
        ]
    lines += ["", "Commands (per row, one per seed; versions in each run.json and peers.json):", ""]
    for row in s["rows"].values():
        cmds = "; ".join(f"`{c}`" for c in row["commands"])
        lines.append(f"- {NAMES[row['trainer']]} ({row['setting']}): {cmds}")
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
        style = {"suited": "-", "defaults": ":"}.get(setting, "--")
        for i, (_, curve) in enumerate(sorted(runs)):
            wall = [p["wall_s"] / 60 for p in curve]
            steps = [p["env_steps"] for p in curve]
            label = f"{NAMES[trainer]} ({setting})" if i == 0 else None
            kw = dict(
                color=colors[trainer], ls=style, lw=1.4, alpha=0.85, label=label, marker=".", ms=4
            )  # (a library that looks at the clock once leaves one point)
            axes[0, 0].plot(wall, [p["reward"] for p in curve], **kw)
            axes[0, 1].plot(steps, [p["reward"] for p in curve], **kw)
            axes[1, 0].plot(wall, [p["held"] for p in curve], **kw)
            axes[1, 1].plot(steps, [p["held"] for p in curve], **kw)
    for ax in axes[0]:
        ax.axhline(best, color="k", lw=0.8, ls="--", label="best constant")
        ax.set_ylim(max(-400, ax.get_ylim()[0]), None)
        ax.set_ylabel(f"return ({s['baselines']['curve_episodes']} curve episodes)")
    for ax in axes[1]:
        ax.set_ylabel("held success")
        ax.set_ylim(-0.02, 1.02)
    for ax in axes[:, 0]:
        ax.set_xlabel("wall clock (min, compilation included)")
    for ax in axes[:, 1]:
        ax.set_xlabel("env steps")
        ax.set_xscale("log")
    axes[0, 0].legend(fontsize=7, ncol=2)
    b = s["baselines"]
    budget = max(r["budget_s"] for r in s["rows"].values())
    where = ("C MuJoCo, 2-core CPU" if b["engine"] == "mujoco"
             else f"MJX, {b['machine'].split(',')[0]}")  # fmt: skip
    fig.suptitle(f"The precision lift (torque, rich_error, 1-4 kg), {where}: every trainer on "
                 f"the same {budget:.0f} s")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def aims_markdown(a: dict) -> str:
    if not a:
        return ""
    labels = list(next(iter(a["return_at_wall"].values())))
    r = a["reach"]
    lines = ["", "Aim 1 (vicjax reaches the best constant's return in at most a fifth of the "
             "fastest peer's wall clock): "]  # fmt: skip
    if "ratio" in r:
        trainer, setting = r["fastest_peer"].split("/")
        lines[-1] += (
            f"vicjax {r['vicjax_s']:.0f} s, fastest peer {NAMES[trainer]} ({setting}) "
            f"{r['fastest_peer_s']:.0f} s: ratio {r['ratio']:.2f}, "
            f"{'met' if r['met'] else 'not met'}."
        )
    lines += [
        "",
        "Aim 2 (vicjax's final return at least every peer's, over seeds; Welch 95% CI):",
        "",
        "| peer (its better setting) | vicjax minus peer | CI from | mean >= 0 | CI above 0 |",
        "|---|---|---|---|---|",
    ]
    for t, d in a["final_return"].items():
        lo, hi = d["ci95"]
        lines.append(f"| {NAMES[t]} ({d['setting']}) | {d['mean']:+.1f} [{lo:+.1f}, {hi:+.1f}] "
                     f"| {_spread(d['spread_of'])} | {'yes' if d['met'] else 'no'} | "
                     f"{'yes' if lo > 0 else 'no'} |")  # fmt: skip
    lines += ["", "Return at equal wall clock (curve episodes; the last snapshot by then, mean "
              "over seeds):", "",
              "| trainer | setting | " + " | ".join(labels) + " |",
              "|---|---|" + "---|" * len(labels)]  # fmt: skip
    for k, row in a["return_at_wall"].items():
        t, setting = k.split("/")
        cells = ["-" if x is None else f"{x['mean']:.1f}" for x in row.values()]
        lines.append(f"| {NAMES[t]} | {setting} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _spread(who: str) -> str:
    return who if who.startswith("one seed") else f"{who}'s seeds"


def per_cpu(s: dict) -> dict:
    """Per CPU model, per trainer and setting: its seeds' env steps/s, wall clock to the best
    constant's return and final return (wall-clock figures compare only within one CPU)."""
    best = s["baselines"]["curve_best_constant_return"]
    out: dict = {}
    for key, recs in s["records"].items():
        for seed, r in sorted(recs, key=lambda x: x[0]):
            row = out.setdefault(_cpu(r["machine"]), {}).setdefault(key, [])
            row.append({"seed": seed, "env_steps_per_s": r["env_steps_per_s"],
                        "reach_s": _reach(r["curve"], best, "wall_s"),
                        "return": r["final"]["learned"]["reward"],
                        "held": r["final"]["learned"]["held"]})  # fmt: skip
    return out


def _secs(x) -> str:
    return "never" if x is None else f"{x:.0f} s"


def per_cpu_markdown(pc: dict) -> str:
    lines = ["", "Per machine (each seed: env steps/s, s to the best constant's return, final "
             "return):", "", "| machine | trainer | setting | seeds |",
             "|---|---|---|---|"]  # fmt: skip
    for cpu, rows in pc.items():
        for key in sorted(rows, key=lambda k: (ORDER.index(k.split("/")[0]), k.split("/")[1])):
            t, setting = key.split("/")
            cells = "; ".join(
                f"s{x['seed']}: {x['env_steps_per_s']:,.0f}/s, {_secs(x['reach_s'])}, "
                f"{x['return']:.1f}"
                for x in rows[key]
            )
            lines.append(f"| {cpu} | {NAMES[t]} | {setting} | {cells} |")
    return "\n".join(lines)


def report(out: Path) -> dict:
    s = summarise(out)
    s["aims"] = aims(s, s["records"])
    s["per_cpu"] = per_cpu(s)
    (out / "peers.json").write_text(
        json.dumps({k: v for k, v in s.items() if k not in ("runs", "records")}, indent=1) + "\n"
    )
    md = markdown(s) + "\n" + aims_markdown(s["aims"]) + "\n" + per_cpu_markdown(s["per_cpu"])
    (out / "table.md").write_text(md + "\n")
    figure(s, out / "curves.png")
    print(md)
    print(f"wrote {out / 'peers.json'}, {out / 'table.md'}, {out / 'curves.png'}")
    return s
