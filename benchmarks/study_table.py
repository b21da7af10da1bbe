"""A sweep's results per variant, over its seeds: the table a study's REPORT quotes (issue 21).

`python benchmarks/study_table.py OUT [--members DIR ...] [--paired A B ...] [--out F]`

OUT is a `python -m vicjax.sweep` output folder (its `summary.csv` and `members/`); each
`--members` folder is another sweep of the same config (other seeds), read with it (a variant
and seed in two folders is refused). For every
variant it gives, as the mean over the variant's seeds with a 95% CI (Student t over seeds):
- the greedy evaluation: success (the thesis's: within the radius at some step), held success
  (still within it when the episode ends), episode reward, final distance, overshoot, settling;
- on the same evaluation episodes: random actions' success, the best constant K's success and
  the learning gain (greedy success minus the best constant's, per member; its sign over the
  seeds is what says whether training learned anything a constant could not do), and the same
  gain in return (where the best constant already succeeds the success gain cannot be
  positive; the return gain can);
- training, the exploring policy: the first judged chunk's (the first to end past the time
  limit: before it only successes can have ended an episode) and the last chunk's success and
  episode reward (the thesis's "points per episode"), the last chunk's success per mass bin,
  and the episodes (summed over the member's environments) before the first judged chunk
  whose success reached 0.9, blank where none did: the thesis's "learns within ~100
  episodes".
Prints a Markdown table and writes the JSON (default OUT/study_table.json). `--paired A B`
gives variant A minus variant B seed by seed (the seeds both have; each member is judged on
its seed's episodes, so the pair shares them) in greedy return, success and held, with the
95% CI over those seeds: where two means' CIs overlap, the paired difference may still
settle their order. It is printed and written beside the JSON (`..._paired.json`).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tomllib
from pathlib import Path

from _report import sweep_rows

from vicjax.compare import over_seeds
from vicjax.runner import BIN_NAMES

LEARNED = 0.9  # exploring success of a chunk that counts as "learned"

EVAL = (
    "eval_success_rate",
    "eval_held_rate",
    "eval_random_success_rate",
    "eval_best_constant_success_rate",
    "learning_gain",
    "eval_episode_reward",
    "eval_final_distance_m",
    "eval_overshoot_m",
    "eval_settle_steps",
    "learning_gain_reward",  # the same gain in return (blank in summaries before issue 33)
)


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _mean(values) -> dict:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return {"mean": float("nan"), "ci95": [float("nan")] * 2, "seeds": 0}
    return over_seeds(finite)


def member_training(rows: list[dict], episode_steps: int) -> dict:
    """One member's exploring-policy figures from its per-chunk rows. A chunk that ends
    before the time limit (`episode_steps` iterations) counts only episodes that ended by
    success, so its rate is 1 whatever the policy: "first" is the first chunk past the limit
    and such chunks never count as learned."""
    judged = [r for r in rows if _float(r["iteration"]) >= episode_steps] or rows[-1:]
    first, last = judged[0], rows[-1]
    seen, to_learn = 0.0, float("nan")
    for r in rows:
        if r in judged and _float(r["success_rate"]) >= LEARNED:
            to_learn = seen
            break
        seen += _float(r["episodes"])
    out = {
        "first_success": _float(first["success_rate"]),
        "first_reward": _float(first["episode_reward"]),
        "last_success": _float(last["success_rate"]),
        "last_reward": _float(last["episode_reward"]),
        "episodes_to_learn": to_learn,
    }
    for b in BIN_NAMES:
        out[f"last_success_{b}"] = _float(last.get(f"success_{b}"))
    return out


def _episode_steps(out: Path, member: int) -> int:
    """The member's time limit from its resolved config (members/member_NNN.json), else the
    thesis's 50."""
    path = out / "members" / f"member_{member:03d}.json"
    if not path.exists():
        return 50
    env = tomllib.loads(json.loads(path.read_text())["config"]).get("env", {})
    return int(env.get("episode_steps", 50))


def _name(row: dict) -> str:
    """A member's setting: the swept columns, which sit between "seed" and the metrics."""
    cols = list(row)
    swept = cols[cols.index("seed") + 1 : cols.index("success_rate")]
    return " ".join(str(row[k]) for k in swept) or "all"


def read_members(out: Path, more=()) -> dict[str, list[dict]]:
    """Each variant's members (their judged and training figures, and seed) from OUT's
    summary and those of the `more` folders (other seeds of the same config)."""
    variants: dict[str, list[dict]] = {}
    for folder, row in sweep_rows([out, *more], key=lambda r: (_name(r), r["seed"])):
        m = int(row["member"])
        with open(folder / "members" / f"member_{m:03d}.csv", newline="") as f:
            chunks = list(csv.DictReader(f))
        fields = {k: _float(row.get(k)) for k in EVAL}
        fields.update(member_training(chunks, _episode_steps(folder, m)))
        fields["seed"] = int(row["seed"])
        fields["best_constant_stiffness"] = row.get("best_constant_stiffness", "")
        variants.setdefault(_name(row), []).append(fields)
    return variants


PAIRED = {"return": "eval_episode_reward", "success": "eval_success_rate", "held": "eval_held_rate"}


def paired(variants: dict[str, list[dict]], a: str, b: str) -> dict:
    """Variant `a` minus variant `b`, seed by seed over the seeds both have, with the mean
    and 95% CI over those seeds (`compare.over_seeds`)."""
    for name in (a, b):
        if name not in variants:
            raise ValueError(f"no variant {name!r}: the variants are {list(variants)}")
    by_seed = [{m["seed"]: m for m in variants[n]} for n in (a, b)]
    seeds = sorted(set(by_seed[0]) & set(by_seed[1]))
    if not seeds:
        raise ValueError(f"{a!r} and {b!r} have no seed in common")
    out = {"a": a, "b": b, "seeds": seeds}
    for label, key in PAIRED.items():
        diff = [by_seed[0][s][key] - by_seed[1][s][key] for s in seeds]
        out[label] = {"per_seed": diff, **over_seeds(diff)}
    return out


def table(out: Path, more=()) -> dict:
    return summarise(read_members(out, more))


def summarise(variants: dict[str, list[dict]]) -> dict:
    """Each variant's figures over its seeds (`read_members`'s members)."""
    result = {}
    for name, members in variants.items():
        keys = [k for k in members[0] if k not in ("seed", "best_constant_stiffness")]
        result[name] = {
            "seeds": [m["seed"] for m in members],
            **{k: _mean([m[k] for m in members]) for k in keys},
            "learned_seeds": sum(math.isfinite(m["episodes_to_learn"]) for m in members),
            "best_constant_stiffness": [m["best_constant_stiffness"] for m in members],
        }
    return result


def _pm(s: dict, digits: int) -> str:
    if not math.isfinite(s["mean"]):
        return "–"
    lo, hi = s["ci95"]
    if not math.isfinite(lo):
        return f"{s['mean']:.{digits}f}"
    return f"{s['mean']:.{digits}f} ± {(hi - lo) / 2:.{digits}f}"


def markdown(result: dict) -> str:
    head = (
        "| setting | greedy success | held | random | best constant | learning gain | "
        "greedy reward | learning gain (return) | overshoot (mm) | settle (steps) | "
        "first-chunk success / reward | last-chunk success / reward | "
        "last-chunk success by mass | episodes to 0.9 (seeds) |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, r in result.items():
        mm = {
            "mean": r["eval_overshoot_m"]["mean"] * 1e3,
            "ci95": [c * 1e3 for c in r["eval_overshoot_m"]["ci95"]],
        }
        bins = " / ".join(
            f"{r[f'last_success_{b}']['mean']:.2f}"
            for b in BIN_NAMES
            if math.isfinite(r[f"last_success_{b}"]["mean"])
        )
        learn = r["episodes_to_learn"]
        learn_s = (
            f"{learn['mean']:.0f} ({r['learned_seeds']}/{len(r['seeds'])})"
            if math.isfinite(learn["mean"])
            else f"– (0/{len(r['seeds'])})"
        )
        cells = [
            name,
            *(_pm(r[k], 3) for k in EVAL[:5]),
            _pm(r["eval_episode_reward"], 0),
            _pm(r["learning_gain_reward"], 1),
            _pm(mm, 1),
            _pm(r["eval_settle_steps"], 1),
            f"{r['first_success']['mean']:.2f} / {r['first_reward']['mean']:.0f}",
            f"{_pm(r['last_success'], 2)} / {_pm(r['last_reward'], 0)}",
            bins,
            learn_s,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--out", dest="json_out", type=Path, default=None)
    ap.add_argument("--members", type=Path, action="append", default=[], metavar="DIR",
                    help="another sweep folder of the same config (other seeds)")  # fmt: skip
    ap.add_argument("--paired", nargs=2, action="append", default=[], metavar=("A", "B"),
                    help="variant A minus variant B, seed by seed")  # fmt: skip
    args = ap.parse_args(argv)
    variants = read_members(args.out, args.members)
    result = summarise(variants)
    print(markdown(result))
    path = args.json_out or args.out / "study_table.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {path}")
    if args.paired:
        pairs = [paired(variants, a, b) for a, b in args.paired]
        for p in pairs:
            cells = ", ".join(
                f"{label} {p[label]['mean']:+.3f} [{p[label]['ci95'][0]:+.3f}, "
                f"{p[label]['ci95'][1]:+.3f}] (per seed "
                + " / ".join(f"{d:+.3f}" for d in p[label]["per_seed"]) + ")"
                for label in PAIRED
            )  # fmt: skip
            print(f"{p['a']} - {p['b']}, seeds {p['seeds']}: {cells}")
        path = path.with_name(path.stem + "_paired.json")
        path.write_text(json.dumps(pairs, indent=1) + "\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
