"""Success where the thesis's lift code measures it, beside the TCP's (issue 33, SPEC 2b).

`python benchmarks/finger_link.py MEMBER [MEMBER ...] [--constants A [A ...]]
    [--offsets 1 2 3 4 5 5.6 6 7 8] [--lateral 0 -1.75] [--out F]`

The thesis's lift code reads two different points. Its law's x_m is the toolbox forward
kinematics plus 0.445 m in z (Listing 3, line 301); its reward and success read the Gazebo link
`left_inner_finger`, minus 0.0682 m in x and nothing in z (lines 108-110). Its reach code reads
the same link minus 0.0682 m in x and 0.066 + 0.435 m in z, and its law x_m = the forward
kinematics alone (Listing 2, lines 106-108 and 264); the reach succeeds in the thesis's figures
within 2.5 cm, so there the two points coincide to within that radius. The lift drops the
z correction and adds 0.445 m to x_m instead, so its measured point lies 0.066 + 0.435 - 0.445
= 5.6 cm above the point its law drives to the goal (within the reach's 2.5 cm), the gripper
held still. A point fixed on the gripper moves with it, so this is a constant offset in z.
One more shift the code does not tell: if its 0.0682 m was measured with the gripper open (as
the reach runs), the lift's finger, closed on the 5 cm cube, sits up to (85 - 50) / 2 = 1.75 cm
nearer the centre, so its point also lies up to 1.75 cm along -x (`--lateral`).

This script judges saved members (their own evaluation episodes, the engine they trained in)
and reads, from each episode's recorded path (`Evaluation.frames.pos`, every one of the
episode's steps, run on to the limit), what the thesis would have measured at a point `h`
above the TCP, for each offset: success (within success_dist at some step), held (within it
for the last hold_steps steps at the limit) and the thesis's return (-dist_scale |x_d - p_h|
per step up to the first arrival, the success bonus at it; the episode ends there). At the
point the member was judged at it must give the judged result again (success, held and
return, checked: it raises otherwise). `--constants` adds the member's controller under those
constant actions on the same episodes (the law's K = k_high a for `vic`; what a constant K
measures at the finger).

The recorded path is the member's measured point: the TCP, unless its `env.measure_offset`
moved it (experiments/thesis_code_finger.toml trains at the code's point). The reading takes
that offset off again, so offsets are always from the TCP; the check is then made at the
member's own point (the TCP, or z + 5.6 cm for such a member).

The members of results/thesis_code_study were trained on the TCP's reward, so their rows say
what the thesis's measurement would report of those policies, not what a policy trained on it
would learn.
Prints each variant's learned rows over its seeds (mean, 95% CI half-width: Student t) at the
TCP and at the code's point. Writes JSON (default results/thesis_code_study/finger_link.json)
after every row; a run again with the same --out keeps the rows it has and adds the rest.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from vicjax import evaluation  # noqa: E402
from vicjax.compare import over_seeds  # noqa: E402
from vicjax.env.tasks import thesis_reward  # noqa: E402
from vicjax.trainer import BIN_NAMES, mass_bins  # noqa: E402

# The offset the code's constants imply (m): the lift's measured point above its law's point.
CODE_OFFSET = 0.066 + 0.435 - 0.445


def measured(pos, goal, offsets, env) -> dict:
    """Success, held and the thesis's return per episode at each offset (dx, dz) (m: along
    world x, and up) of the point read from the TCP.

    pos (T, B, 3) the TCP after each step, goal (B, 3), env the judged `EnvParams`."""
    steps = pos.shape[0]
    r, hold = float(env.success_dist), int(env.hold_steps)
    out = {}
    for dx, dz in offsets:
        p = pos + np.array([dx, 0.0, dz])
        diff = goal[None] - p
        dist = np.linalg.norm(diff, axis=-1)  # (T, B)
        near = dist <= r
        success = near.any(axis=0)
        first = np.where(success, near.argmax(axis=0), steps - 1)  # the episode's last step
        upto = np.arange(steps)[:, None] <= first[None]
        arrival = near & (np.arange(steps)[:, None] == first)
        # the env's own reward of a step (one place for its terms), over steps and episodes
        step_reward = jax.vmap(jax.vmap(lambda d, a: thesis_reward(d, a, env)))
        reward = np.asarray(step_reward(jnp.asarray(diff), jnp.asarray(arrival)), np.float64)
        ret = (reward * upto).sum(axis=0)
        held = near[steps - hold :].all(axis=0)
        out[(dx, dz)] = {"success": success, "held": held, "return": ret}
    return out


def name(dx: float, dz: float) -> str:
    """A row's key: "tcp", "z+5.6cm" or "x-1.75cm z+5.6cm"."""
    if dx == 0 and dz == 0:
        return "tcp"
    z = f"z{dz * 100:+.3g}cm"
    return z if dx == 0 else f"x{dx * 100:+.3g}cm {z}"


def summarise(per: dict, mass) -> dict:
    bins = np.asarray(mass_bins(mass))
    rows = {}
    for h, m in per.items():
        row = {k: float(np.mean(v)) for k, v in m.items()}
        row["by_mass"] = {
            bin_name: {k: float(np.mean(v[bins[:, b]])) for k, v in m.items()}
            for b, bin_name in enumerate(BIN_NAMES)
            if bins[:, b].any()
        }
        rows[name(*h)] = row
    return rows


def check_judged(per0: dict, judged: dict, where: str) -> None:
    """At the member's own measured point (the TCP unless its env.measure_offset moves it): the
    judging's own success, held and return, or this reading is wrong."""
    pairs = (("success", "success_rate"), ("held", "held_rate"), ("return", "episode_reward"))
    for ours, theirs in pairs:
        a, b = float(np.mean(per0[ours])), float(judged[theirs])
        if not np.isclose(a, b, rtol=1e-4, atol=1e-3):
            raise AssertionError(f"{where}: {ours} at the TCP read {a}, the judging says {b}")


def variant(member: Path) -> str | None:
    """The member's variant as its study's summary.csv names it (None outside a study)."""
    summary = member.parent.parent / "summary.csv"
    if not summary.exists():
        return None
    for row in csv.DictReader(summary.open()):
        if f"member_{int(row['member']):03d}" == member.name:
            return f"{row['variant']}, seed {row['seed']}"
    return None


def one(member: Path, constant, offsets) -> dict:
    j = evaluation.judge(member, constant=constant, baselines=False)
    # every round's episodes, in order (a member of one environment, as the thesis's
    # protocol trains, is judged in as many rounds as episodes)
    pos = np.concatenate([np.asarray(e.frames.pos, np.float64) for e in j.rounds], axis=1)
    goal = np.concatenate([np.asarray(e.goal, np.float64) for e in j.rounds], axis=0)
    mass = np.concatenate([np.asarray(e.mass) for e in j.rounds], axis=0)
    if pos.shape[1] != int(j.result["episodes"]):
        raise ValueError(
            f"{member}: {len(j.rounds)} rounds of {pos.shape[1]} episodes, judged "
            f"{j.result['episodes']}"
        )
    env = j.config.hyper().env
    own = np.asarray(env.measure_offset, np.float64)
    if own[1] != 0.0:
        raise ValueError(f"{member}: a measure_offset along y ({own.tolist()}) is not read here")
    judged_at = (round(float(own[0]), 6), round(float(own[2]), 6))
    pos = pos - own  # the TCP's path, whatever point the member was judged at
    per = measured(pos, goal, list(dict.fromkeys([(0.0, 0.0), judged_at, *offsets])), env)
    check_judged(per[judged_at], j.result, f"{member} {constant}")
    return {
        "member": member.name,
        "path": str(member),
        "variant": variant(member),
        "policy": "learned" if constant is None else {"constant_action": list(constant)},
        "episodes": int(pos.shape[1]),
        "at": summarise(per, mass),
    }


TABLE = ("tcp", "z+5.6cm", "x-1.75cm z+5.6cm")


def by_variant(rows: list[dict]) -> dict:
    """Each variant's learned rows over its seeds (`vicjax.compare.over_seeds`), at the TCP and
    at the code's point (with and without the lateral shift): success, held, return."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        if r["policy"] == "learned" and r["variant"]:
            groups.setdefault(r["variant"].split(", seed")[0], []).append(r)
    return {
        v: {
            at: {k: over_seeds([r["at"][at][k] for r in rs]) for k in ("success", "held", "return")}
            for at in TABLE
            if all(at in r["at"] for r in rs)
        }
        for v, rs in groups.items()
    }


def print_table(table: dict) -> None:
    def cell(s):
        half = (s["ci95"][1] - s["ci95"][0]) / 2
        return f"{s['mean']:.3g} ± {half:.2g}" if half == half else f"{s['mean']:.3g}"

    print("| variant | at | seeds | success | held | return |\n|---|---|---|---|---|---|")
    for v, ats in table.items():
        for at, m in ats.items():
            seeds = m["success"]["seeds"]
            print(f"| {v} | {at} | {seeds} | {cell(m['success'])} | {cell(m['held'])} "
                  f"| {cell(m['return'])} |")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("members", nargs="+", type=Path)
    ap.add_argument("--constants", nargs="*", type=float, default=[], help="actions in [-1, 1]")
    offsets = [1, 2, 3, 4, 5, 5.6, 6, 7, 8]
    ap.add_argument("--offsets", nargs="*", type=float, default=offsets, help="cm up")
    ap.add_argument("--lateral", nargs="*", type=float, default=[0.0, -1.75], help="cm along x")
    ap.add_argument("--out", type=Path, default=ROOT / "results/thesis_code_study/finger_link.json")
    a = ap.parse_args(argv)
    offsets = [(round(x / 100.0, 6), round(z / 100.0, 6)) for x in a.lateral for z in a.offsets]
    # resumable: rows already in --out are kept, and the file is rewritten after every row
    prior = json.loads(a.out.read_text()) if a.out.exists() else {}
    rows, seconds = prior.get("rows", []), prior.get("seconds", 0.0)
    # a row is its member's folder and policy: members of other seeds' sweeps share names
    # (member_000) but not folders; rows written before folders were kept match by name
    done = {(r.get("path"), r["member"] if "path" not in r else None, json.dumps(r["policy"]))
            for r in rows}  # fmt: skip
    command = "python benchmarks/finger_link.py " + " ".join(argv or sys.argv[1:])
    commands = [*prior.get("commands", []), command]  # each run that added rows
    a.out.parent.mkdir(parents=True, exist_ok=True)
    for m in a.members:
        for c in [None, *([x] for x in a.constants)]:
            policy = "learned" if c is None else {"constant_action": c}
            p = json.dumps(policy)
            if (str(m), None, p) in done or (None, m.name, p) in done:
                continue
            t = time.time()
            rows.append(one(m, c, offsets))
            seconds += time.time() - t
            row = rows[-1]["at"]
            tcp, up = row[name(0, 0)]["success"], row.get(name(0, CODE_OFFSET), {}).get("success")
            print(f"{m.name} {c or 'learned'}: success at the TCP {tcp:.3f}, at +5.6 cm {up}"
                  f" ({time.time() - t:.0f} s)", flush=True)  # fmt: skip
            result = {
                "date": date.today().isoformat(),
                "commands": commands,
                "code_offset_m": CODE_OFFSET,
                "seconds": round(seconds, 1),
                "rows": rows,
                "by_variant": by_variant(rows),
            }
            a.out.write_text(json.dumps(result, indent=2) + "\n")
    if rows:
        print_table(by_variant(rows))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
