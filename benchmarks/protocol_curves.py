"""The thesis's own protocol read as its Figures 5.1-5.12 read: the per-episode return of each
run and its 100-episode running average, with the thesis's level marked (issue 33).

`python benchmarks/protocol_curves.py OUT [--thesis-level 2000] [--level VARIANT=RETURN ...]
[--window 100] [--early 100] [--xmax EPISODES] [--members DIR ...]`

OUT is a sweep's output folder of the protocol (`experiments/thesis_code_protocol_*.toml`: one
environment a member, episodes in sequence, an update a step); each `--members` folder is
another sweep of it (other seeds), read with OUT's members, its rows named by their folder.
Each training row of a member (`members/member_NNN.csv`) is one chunk: the episodes it
finished and their mean return. From those it computes, per member:
- the running average of the return over the last `window` episodes at each chunk (whole
  chunks, weighted by their episodes, going back until at least `window` episodes are in; over
  all episodes so far while fewer have finished), as the thesis draws it;
- "most learning within `early` episodes", as the thesis states it: the fraction of the rise
  from the first chunk's mean (the warm-up's random actions) to the last `window` episodes'
  mean that the 20-episode mean at episode `early` has made (above 0.5: most of it), and the
  episode at which the 20-episode mean first reaches 90% of that rise, with the environment
  steps played by then (neither where the return does not rise). A policy that arrives ends
  its episode, so its episodes are shorter than the thesis's 50 steps: the steps say how
  much of the budget the rise took where the episode count alone would overstate it.

Prints a table per variant (mean over seeds, 95% CI half-width: Student t), writes
OUT/protocol_curves.json and OUT/protocol_curves.png (a panel per variant: each seed's chunk
returns thin, its running average thick, the thesis's level dashed (`--level` gives a
variant its own figure's level), `early` dotted; `--xmax` shows the thesis's first episodes
only, as its figures do, while the table reads every episode).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections import defaultdict
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _report import sweep_rows  # noqa: E402

from vicjax.compare import over_seeds  # noqa: E402

SHORT = 20  # episodes in the mean read at episode `early` (4 chunks of the protocol)


def running_mean(counts, means, window: int) -> np.ndarray:
    """At each chunk, the mean return of the last >= `window` episodes: whole chunks back from
    it, weighted by the episodes each finished (all of them while fewer have finished). A chunk
    that finished none adds nothing; NaN until one has."""
    counts = np.asarray(counts, np.float64)
    sums = counts * np.nan_to_num(np.asarray(means, np.float64))
    out = np.full(len(counts), np.nan)
    for c in range(len(counts)):
        n = s = 0.0
        for j in range(c, -1, -1):
            n += counts[j]
            s += sums[j]
            if n >= window:
                break
        if n > 0:
            out[c] = s / n
    return out


def early_learning(counts, means, window: int, early: int, steps=None) -> dict:
    """The rise from the first chunk that finished an episode to the last `window` episodes'
    mean, and how much of it the `SHORT`-episode mean at episode `early` has made; with the
    first episode at which that mean reaches 90% of the rise (None if it never does) and,
    given each chunk's cumulative environment `steps`, the steps played by then."""
    counts = np.asarray(counts, np.float64)
    done = np.cumsum(counts)
    first = int(np.argmax(counts > 0))
    start = float(np.asarray(means, np.float64)[first])
    short = running_mean(counts, means, SHORT)
    avg = running_mean(counts, means, window)
    end = float(avg[-1])
    rise = end - start
    at = int(np.searchsorted(done, early))  # the chunk in which episode `early` ends
    at = min(at, len(counts) - 1)
    frac = float((short[at] - start) / rise) if rise > 0 else math.nan  # no rise: no share
    reached = np.nonzero(short >= start + 0.9 * rise)[0] if rise > 0 else []
    out = {
        "first_chunk_return": start,
        "final_running_average": end,
        "max_running_average": float(np.nanmax(avg)),
        "episodes": int(done[-1]),
        f"mean_{SHORT}_at_{early}": float(short[at]),
        f"fraction_of_rise_at_{early}": frac,
        "episode_at_90pct": int(done[reached[0]]) if len(reached) else None,
    }
    if steps is not None:
        out["step_at_90pct"] = int(np.asarray(steps)[reached[0]]) if len(reached) else None
    return out


def _member(out: Path, member: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    rows = list(csv.DictReader(open(out / "members" / f"member_{member:03d}.csv")))
    counts = np.array([float(r["episodes"] or 0) for r in rows])
    means = np.array([float(r["episode_reward"]) if r["episode_reward"] else np.nan for r in rows])
    has_steps = bool(rows) and "env_steps" in rows[0]
    steps = np.array([int(r["env_steps"]) for r in rows]) if has_steps else None
    return counts, means, steps


def _levels(default: float, given: list[str], variants) -> dict[str, float]:
    """Each variant's marked return: `default`, or its own from VARIANT=RETURN."""
    levels = {v: default for v in variants}
    for item in given:
        name, sep, value = item.partition("=")
        if not sep or name not in levels:
            raise SystemExit(f"--level {item!r}: want VARIANT=RETURN, VARIANT in {list(levels)}")
        levels[name] = float(value)
    return levels


def _ci(values) -> tuple[float, float]:
    """(mean, 95% CI half-width) over seeds of the finite values (`compare.over_seeds`)."""
    x = [v for v in values if v is not None and np.isfinite(v)]
    if not x:
        return math.nan, math.nan
    s = over_seeds(x)
    return s["mean"], s["ci95"][1] - s["mean"]


def _cell(t: dict, key: str, digits: int = 0) -> str:
    mean, half = t[key]
    return f"{mean:,.{digits}f} ± {half:,.{digits}f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out")
    ap.add_argument("--thesis-level", type=float, default=2000.0, help="the return marked")
    ap.add_argument("--level", action="append", default=[], metavar="VARIANT=RETURN",
                    help="a variant's own figure's return, marked instead")  # fmt: skip
    ap.add_argument("--xmax", type=float, default=None, help="the episodes the figure shows")
    ap.add_argument("--members", action="append", default=[], metavar="DIR",
                    help="another sweep folder of the same protocol (other seeds)")  # fmt: skip
    ap.add_argument("--window", type=int, default=100, help="episodes in the running average")
    ap.add_argument("--early", type=int, default=100, help="the thesis's 'within N episodes'")
    a = ap.parse_args(argv)
    out = Path(a.out)
    try:
        summary = sweep_rows([out, *a.members])
    except ValueError as err:
        raise SystemExit(str(err)) from None
    by_variant: dict[str, list[dict]] = defaultdict(list)
    curves: dict[str, list] = defaultdict(list)
    for folder, r in summary:
        m = int(r["member"])
        counts, means, steps = _member(folder, m)
        row = {
            **({} if folder == out else {"folder": str(folder)}),
            "member": m,
            "seed": int(r["seed"]),
            **early_learning(counts, means, a.window, a.early, steps),
        }
        by_variant[r["variant"]].append(row)
        curves[r["variant"]].append(
            (np.cumsum(counts), means, running_mean(counts, means, a.window))
        )
    levels = _levels(a.thesis_level, a.level, by_variant)
    frac_key = f"fraction_of_rise_at_{a.early}"
    table = {}
    print(
        f"| variant | seeds | first chunk | {a.early}-episode share of the rise | episode at 90% "
        f"| steps at 90% | final {a.window}-episode average | its maximum | thesis |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for v, rows in by_variant.items():
        t = {
            k: _ci([r.get(k) for r in rows])
            for k in ("first_chunk_return", frac_key, "episode_at_90pct", "step_at_90pct",
                      "final_running_average", "max_running_average")
        }  # fmt: skip
        t["never_at_90pct"] = sum(r["episode_at_90pct"] is None for r in rows)
        table[v] = t
        print(
            f"| {v} | {len(rows)} | {_cell(t, 'first_chunk_return')} | {_cell(t, frac_key, 2)} | "
            f"{_cell(t, 'episode_at_90pct')} ({t['never_at_90pct']} never) | "
            f"{_cell(t, 'step_at_90pct')} | "
            f"{_cell(t, 'final_running_average')} | {_cell(t, 'max_running_average')} | "
            f"{levels[v]:,.0f} |"
        )
    _plot(out / "protocol_curves.png", curves, levels, a)
    path = out / "protocol_curves.json"
    path.write_text(json.dumps({
        "date": date.today().isoformat(),
        "command": "python benchmarks/protocol_curves.py " + " ".join(argv or sys.argv[1:]),
        "window": a.window, "early": a.early, "short": SHORT, "thesis_level": a.thesis_level,
        "thesis_levels": levels, "xmax": a.xmax,
        "members": by_variant, "by_variant": table,
    }, indent=2) + "\n")  # fmt: skip
    print(f"wrote {path}")
    return 0


def _plot(path: Path, curves: dict, levels: dict, a) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 3.6), squeeze=False)
    for ax, (v, runs) in zip(axes[0], curves.items(), strict=True):
        for i, (done, means, avg) in enumerate(runs):
            color = f"C{i}"
            ax.plot(done, means, color=color, alpha=0.3, lw=0.8)
            ax.plot(done, avg, color=color, lw=2)
        ax.axhline(levels[v], color="k", ls="--", lw=1, label=f"thesis: {levels[v]:g}")
        if a.xmax is not None:
            ax.set_xlim(0, a.xmax)
        ax.axvline(a.early, color="k", ls=":", lw=1, label=f"{a.early} episodes")
        ax.set_title(f"{v}\nthin: a chunk's mean; thick: {a.window}-episode average", fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylabel("return")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
