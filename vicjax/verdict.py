"""`python -m vicjax.verdict STUDY [--members DIR ...] --out DIR`: a study's learned policies
against the strongest baselines without feedback, on episodes no choice was made on (issue 32).

STUDY is a sweep's folder (its `config.toml`, `members/member_*/` and `comparison_000.json`,
whose grid's best constant starts the search). The searches (`compare.searched_baselines`):
the best constant K (K_x, K_y, K_z untied) and the best open-loop schedule of `--segments`
per axis, chosen on `--selection-episodes` episodes, and each one's per-mass oracle, chosen
per `--bin-kg` bin on `--per-bin-episodes` episodes of that bin. Then every member (STUDY's
and those of each `--members` sweep folder: other seeds of the same config; with `--variant`,
only that variant's members of a sweep of several, on its own task, from the grid of the
program that trained it) and every baseline is judged on `--test-episodes` test episodes:
return, held and success, and the paired per-episode gain of each member over each baseline
with its 95% CI, and over seeds.

The ladder of the verdict, each step a paired difference on the test episodes: best
constant -> best schedule (what timing adds) -> per-mass schedule (what knowing the mass
adds) -> learned policy (what feedback adds beyond both).

Selection, per-bin and test episodes come from keys drawn for this module and used nowhere
else (SELECTION_SEED, PER_BIN_SEED, TEST_SEED), never from a run's seed. The searches are
resumable: every choice, and the state of a search in flight after each of its batches, is
saved to OUT/search.json, and a second call goes on from it. Costs (seconds, evaluations,
episode rounds) are in the JSON. `--oracles` names the per-mass oracles to search and judge
(a verdict can be judged before the costlier schedule oracle is searched: its ladder step is
then left out); `--search-only` stops after the choices. Each compass batch of schedules
plays its rounds in one vmapped call (`compare.Episodes.scores`). `--pattern` gives the
searches made from then on the compass's pattern move (a 10-segment schedule's 30
dimensions); `--search-engine` makes them in another engine than the judging's (MJX on a GPU
for a study judged in C MuJoCo: the same episodes, the search's cost a GPU's), each choice
recording its engine. Each member is also judged against its open-loop twins (`twins`: its
own mean K per step played without feedback, overall and per mass bin), which need no search:
`--twins-only` judges them alone (twins.json, twin_outcomes.npz)."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from datetime import date
from pathlib import Path

import jax
import numpy as np

from vicjax import compare, plots, programs, rollouts, runner
from vicjax import config as vcfg
from vicjax.env import ENGINES

SELECTION_SEED = 32_001  # drawn for issue 32: the searches' episodes
PER_BIN_SEED = 32_002  # the per-mass oracles' episodes
TEST_SEED = 32_003  # the verdict's episodes
OUTCOMES_SAVED = ("reward", "held", "peak_force")  # per test episode, in test_outcomes.npz
TWIN_BIN_KG = 1.0  # the mass twins' bins (the selection's 256 episodes: about 85 a bin)


def episodes(cfg: vcfg.Config, seed: int, n: int) -> compare.Episodes:
    """`n` episodes of `cfg`'s task from PRNGKey(seed), on programs of min(n, num_envs) worlds
    (a round of the study's 1024 worlds would be paid for 64 episodes otherwise)."""
    cfg = vcfg.with_values(cfg, {"env.num_envs": min(n, cfg.env.num_envs)})
    progs = programs.for_run(cfg.spec())
    return compare.Episodes(progs, cfg.hyper(), jax.random.PRNGKey(seed), n)


def member_dirs(study: Path, extra: list[Path], variant: str | None = None) -> list[Path]:
    """The members judged: every `members/member_*/` of STUDY and of each `extra` sweep
    folder, or with `variant` those its `summary.csv` names under that variant (a sweep of
    several variants keeps them side by side)."""
    dirs = []
    for folder in (study, *extra):
        found = sorted(p for p in (folder / "members").glob("member_*") if p.is_dir())
        if variant is not None:
            with open(folder / "summary.csv", newline="") as f:
                mine = {int(r["member"]) for r in csv.DictReader(f) if r["variant"] == variant}
            found = [p for p in found if int(p.name.split("_")[1]) in mine]
        if not found:
            raise SystemExit(f"{folder}: no members/member_*/ folders"
                             + (f" of variant {variant!r}" if variant else ""))  # fmt: skip
        dirs += found
    return dirs


def study_comparison(study: Path, variant: str | None) -> dict:
    """The study's comparison whose grid's best constant starts the searches: its first
    program's (`comparison_000.json`), or the one of the program that trained `variant`."""
    if variant is None:
        return json.loads((study / "comparison_000.json").read_text())
    for path in sorted(study.glob("comparison_*.json")):
        c = json.loads(path.read_text())
        if any(v.get("variant") == variant for v in c["member_values"]):
            return c
    raise SystemExit(f"{study}: no comparison_*.json holds variant {variant!r}")


def judge_members(
    dirs: list[Path], test: compare.Episodes, mass: np.ndarray | None, overrides: dict | None = None
) -> list[dict]:
    """Each member's greedy policy on the test episodes: its per-episode outcomes (and K per
    step) and seed; `mass` (unless None) checks the episodes are the baselines'.
    `overrides` ({"env.key": value}) are the test's own settings of the episodes (other
    masses, another goal), applied to each member's config as to the test's."""
    out = []
    for d in dirs:
        r = runner.restore(d)
        # judged in the test's engine and batch: the rest of its task must be the study's
        cfg = vcfg.with_values(r.config, {"env.num_envs": test.progs.spec.num_envs,
                                          "env.engine": test.progs.spec.env.engine,
                                          **(overrides or {})})  # fmt: skip
        if cfg.spec() != test.progs.spec:
            raise SystemExit(f"{d}: its task is not the study's (another spec)")
        hyper = cfg.hyper()
        evs = rollouts.rounds(test.progs, r.actor, hyper, test.key, test.n)
        own = compare.outcomes(evs, test.n) | {"k_mean": compare.mean_stiffness(evs, test.n)}
        own["k_step"], own["live"] = compare.step_stiffness(evs, test.n)
        if mass is not None and not np.array_equal(own["mass"], mass):
            raise RuntimeError(f"{d} was judged on other episodes than the baselines")
        out.append({"dir": d, "seed": r.config.train.seed, "outcomes": own})
    return out


def ladder(test: dict) -> dict:
    """The paired steps between the baselines (pooled over the test episodes, 95% CI)."""
    steps = (("timing", "schedule", "constant"), ("mass", "schedule_oracle", "schedule"),
             ("mass_alone", "constant_oracle", "constant"))  # fmt: skip
    return {
        name: {m: compare.paired_gain(test[a][m], test[b][m]) for m in ("reward", "held")}
        | {"of": f"{a} - {b}"}
        for name, a, b in steps
        if a in test and b in test  # an oracle not searched (--oracles) leaves its step out
    }


def summary(members: list[dict], baselines: dict, mass: np.ndarray) -> dict:
    """Per member compare.judge against every baseline; over seeds, the mean paired gain in
    return and held with its 95% CI (Student t over the seeds' means)."""
    per = []
    for m in members:
        own = {k: m["outcomes"][k] for k in ("reward", "held", "success")}
        per.append({"seed": m["seed"], "dir": str(m["dir"]),
                    **compare.judge(own, baselines, mass)})  # fmt: skip
    over = {}
    for name in baselines:
        over[name] = {
            metric: compare.over_seeds([p["gain"][name][metric]["all"]["mean"] for p in per])
            for metric in ("reward", "held")
        }
        over[name]["seeds_above"] = sum(
            p["gain"][name]["reward"]["all"]["ci95"][0] > 0 for p in per
        )
    learned = {k: compare.over_seeds([p["learned"][k] for p in per]) for k in ("reward", "held")}
    return {"members": per, "over_seeds": over, "learned": learned}


def stiffness_by_mass(members: list[dict], chosen: dict, mass: np.ndarray, edges) -> dict:
    """The learned K against the mass for every seed, beside the searched oracles' (issue 32's
    report): per oracle bin of `edges` (kg), each member's mean over the bin's test episodes of
    its per-episode mean K (N/m per axis), the constant oracle's K and the schedule oracle's
    mean over its equal segments (its mean over the episode's time)."""
    edges = np.asarray(edges, np.float64)
    fine = compare.bin_of(mass, edges)
    bins = range(len(edges) - 1)

    def per_bin(k):
        return [k[fine == b].mean(0).tolist() if (fine == b).any() else None for b in bins]

    return {
        "mass_kg": [[float(edges[b]), float(edges[b + 1])] for b in bins],
        "seeds": {str(m["seed"]): per_bin(np.asarray(m["outcomes"]["k_mean"])) for m in members},
        **{f"{name}_oracle": [np.asarray(chosen[f"{name}_oracle/{b}"]["stiffness_n_per_m"],
                                         np.float64).reshape(-1, 3).mean(0).tolist()
                              for b in bins]
           for name in compare.ORACLES if all(f"{name}_oracle/{b}" in chosen for b in bins)},
    }  # fmt: skip


def peak_force_by_mass(members: list[dict], tests: dict, mass: np.ndarray) -> dict:
    """The task's peak contact push per episode (N beyond the weight: the place task's landing;
    0 for a task without contact) against the mass, per 1 kg bin of the test episodes: each
    baseline's and each seed's mean and 90th percentile over the bin's episodes."""
    edges = np.arange(np.floor(mass.min()), np.ceil(mass.max()) + 0.5)
    fine = compare.bin_of(mass, edges)
    bins = [b for b in range(len(edges) - 1) if (fine == b).any()]

    def per_bin(peak):
        peak = np.asarray(peak, np.float64)
        return [{"mean": float(peak[fine == b].mean()),
                 "p90": float(np.percentile(peak[fine == b], 90))} for b in bins]  # fmt: skip

    return {
        "mass_kg": [[float(edges[b]), float(edges[b + 1])] for b in bins],
        "baselines": {k: per_bin(v["peak_force"]) for k, v in tests.items()},
        "seeds": {str(m["seed"]): per_bin(m["outcomes"]["peak_force"]) for m in members},
    }


def twins(
    on_selection: list[dict],
    members: list[dict],
    test: compare.Episodes,
    mass: np.ndarray,
    bin_kg: float = TWIN_BIN_KG,
) -> tuple[dict, dict]:
    """Each member against its open-loop twins on the test episodes: "twin" plays, open loop,
    the member's own mean K at each step over its selection episodes (`on_selection`, the
    same members judged there), "mass_twin" gives each test episode that profile of its
    mass's `bin_kg` bin. learned - twin is what the member's feedback adds beyond its own
    timing; learned - mass_twin, beyond its timing and the cube's mass. Returns (the table:
    per seed and over seeds, with each twin's profile; the per-episode outcomes)."""
    edges = compare.oracle_edges(test, bin_kg)
    fine = compare.bin_of(mass, edges)
    per, outs = [], {}
    for s, m in zip(on_selection, members, strict=True):
        if s["seed"] != m["seed"]:
            raise ValueError("twins: the members on the selection and test episodes differ")
        k, live = s["outcomes"]["k_step"], s["outcomes"]["live"]
        prof = compare.stiffness_profile(k, live)
        sel_bin = compare.bin_of(s["outcomes"]["mass"], edges)
        by_bin = np.stack([compare.stiffness_profile(k[sel_bin == b], live[sel_bin == b])
                           if (sel_bin == b).any() else prof
                           for b in range(len(edges) - 1)])  # fmt: skip
        tw = {"twin": test.outcomes(prof), "mass_twin": test.outcomes_each(by_bin[fine])}
        for name, o in tw.items():
            if not np.array_equal(o["mass"], mass):
                raise RuntimeError(f"the {name} was judged on other episodes than the member")
            outs[f"seed{m['seed']}.{name}"] = o
        own = m["outcomes"]
        per.append({
            "seed": m["seed"],
            "learned": {x: float(np.mean(own[x])) for x in ("reward", "held")},
            **{name: {x: float(np.mean(o[x])) for x in ("reward", "held")}
               for name, o in tw.items()},
            "gain": {name: {x: compare.paired_gain(own[x], o[x]) for x in ("reward", "held")}
                     for name, o in tw.items()},
            "profile_n_per_m": prof.tolist(),
            "profile_by_mass_n_per_m": by_bin.tolist(),
        })  # fmt: skip
    over = {name: {x: compare.over_seeds([p["gain"][name][x]["mean"] for p in per])
                   for x in ("reward", "held")}
            for name in ("twin", "mass_twin")}  # fmt: skip
    for name in over:
        over[name]["seeds_above"] = sum(p["gain"][name]["reward"]["ci95"][0] > 0 for p in per)
        over[name]["seeds_below"] = sum(p["gain"][name]["reward"]["ci95"][1] < 0 for p in per)
    table = {"mass_kg": [[float(edges[b]), float(edges[b + 1])] for b in range(len(edges) - 1)],
             "members": per, "over_seeds": over}  # fmt: skip
    return table, outs


def twins_markdown(t: dict) -> str:
    lines = ["Each seed against its open-loop twins (its own mean K per step, and per "
             f"{t['mass_kg'][0][1] - t['mass_kg'][0][0]:g} kg mass bin, played without "
             "feedback; paired over the test episodes, 95% CI):", "",
             "| seed | learned | twin | learned - twin | mass twin | learned - mass twin | "
             "held: learned / twin / mass twin |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for p in t["members"]:
        g, h = p["gain"]["twin"]["reward"], p["gain"]["mass_twin"]["reward"]
        lines.append(
            f"| {p['seed']} | {p['learned']['reward']:.1f} | {p['twin']['reward']:.1f} | "
            f"{g['mean']:+.1f} [{g['ci95'][0]:+.1f}, {g['ci95'][1]:+.1f}] | "
            f"{p['mass_twin']['reward']:.1f} | "
            f"{h['mean']:+.1f} [{h['ci95'][0]:+.1f}, {h['ci95'][1]:+.1f}] | "
            f"{p['learned']['held']:.3f} / {p['twin']['held']:.3f} / "
            f"{p['mass_twin']['held']:.3f} |"
        )
    for name, o in t["over_seeds"].items():
        r = o["reward"]
        lines.append(f"| over seeds: learned - {name.replace('_', ' ')} | | | "
                     f"{r['mean']:+.1f} [{r['ci95'][0]:+.1f}, {r['ci95'][1]:+.1f}] "
                     f"({o['seeds_above']} above, {o['seeds_below']} below) | | | |")  # fmt: skip
    return "\n".join(lines)


def markdown(res: dict) -> str:
    b, s = res["baselines"], res["summary"]
    lines = [
        f"Test episodes: {res['test_episodes']} (key {TEST_SEED}); choices on "
        f"{res['selection_episodes']} selection episodes (key {SELECTION_SEED}) and "
        f"{res['per_bin_episodes']} per {res['bin_kg']} kg bin (key {PER_BIN_SEED}); "
        f"{len(s['members'])} members (seeds {', '.join(str(m['seed']) for m in s['members'])}).",
        "",
        "| baseline | its stiffness (N/m) | return | held | learned minus it, over seeds "
        "| held gain | seeds above (CI) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, o in b.items():
        g = s["over_seeds"][name]
        lo, hi = g["reward"]["ci95"]
        hlo, hhi = g["held"]["ci95"]
        lines.append(
            f"| {name} | {res['stiffness'].get(name, '-')} | {o['reward']:.1f} | {o['held']:.3f} | "
            f"{g['reward']['mean']:+.1f} [{lo:+.1f}, {hi:+.1f}] | "
            f"{g['held']['mean']:+.3f} [{hlo:+.3f}, {hhi:+.3f}] | "
            f"{g['seeds_above']} of {len(s['members'])} |"
        )
    for name, c in res.get("chosen", {}).items():
        if name != compare.PARTIAL and not c.get("converged", True):
            lines += ["", f"The {name} search stopped at its budget (`--max-batches`): "
                      f"{c['batches']} batches, {c['evals']} evaluations, its step still "
                      f"{max(c['state']['step']):g} N/m (it converges below "
                      f"{compare.SEARCH_MIN_STEP:g}): its choice is a lower bound on the best "
                      f"{name.replace('_', ' ')}."]  # fmt: skip
    ln = s["learned"]
    lines += [
        "",
        f"Learned: return {ln['reward']['mean']:.1f} [{ln['reward']['ci95'][0]:.1f}, "
        f"{ln['reward']['ci95'][1]:.1f}], held {ln['held']['mean']:.3f} over seeds.",
        "",
        "The ladder (paired over the test episodes, pooled; 95% CI):",
        "",
        "| step | difference | return | held |",
        "|---|---|---|---|",
    ]
    for name, st in res["ladder"].items():
        r, h = st["reward"], st["held"]
        lines.append(
            f"| {name} | {st['of']} | {r['mean']:+.1f} [{r['ci95'][0]:+.1f}, {r['ci95'][1]:+.1f}] "
            f"| {h['mean']:+.3f} [{h['ci95'][0]:+.3f}, {h['ci95'][1]:+.3f}] |"
        )
    pf = res.get("peak_force_by_mass")
    rows = {**pf["baselines"], **{f"seed {k}": v for k, v in pf["seeds"].items()}} if pf else {}
    if any(c["p90"] > 0 for cells in rows.values() for c in cells):
        spans = [f"{lo:g}-{hi:g} kg" for lo, hi in pf["mass_kg"]]
        lines += ["", "Peak contact push beyond the weight (N; mean / 90th percentile of the "
                  "episodes of each mass bin):", "", "| who | " + " | ".join(spans) + " |",
                  "|---|" + "---|" * len(spans)]  # fmt: skip
        for who, cells in rows.items():
            lines.append(f"| {who} | " + " | ".join(f"{c['mean']:.1f} / {c['p90']:.1f}"
                                                     for c in cells) + " |")  # fmt: skip
    return "\n".join(lines)


def _k(x) -> str:
    rows = np.asarray(x, np.float64).reshape(-1, 3)
    return " / ".join("(" + ", ".join(f"{v:.0f}" for v in r) + ")" for r in rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m vicjax.verdict", description=__doc__.split("\n")[0]
    )
    ap.add_argument("study", type=Path)
    ap.add_argument("--members", type=Path, action="append", default=[],
                    help="another sweep folder of the same config (other seeds)")  # fmt: skip
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--selection-episodes", type=int, default=256)
    ap.add_argument("--per-bin-episodes", type=int, default=64)
    ap.add_argument("--test-episodes", type=int, default=1024)
    ap.add_argument("--segments", type=int, default=3)
    ap.add_argument("--bin-kg", type=float, default=compare.ORACLE_BIN_KG)
    ap.add_argument("--engine", choices=ENGINES, default=None,
                    help="the engine to search and judge in (default: the study's)")  # fmt: skip
    ap.add_argument("--search-engine", choices=ENGINES, default=None,
                    help="the searches' engine (default: the judging's)")  # fmt: skip
    ap.add_argument("--variant", default=None,
                    help="one variant of a sweep of several (summary.csv's name)")  # fmt: skip
    ap.add_argument("--search-only", action="store_true", help="stop after the choices")
    ap.add_argument("--twins-only", action="store_true",
                    help="the members against their open-loop twins alone")  # fmt: skip
    ap.add_argument("--pattern", action="store_true",
                    help="the compass's pattern move (many segments)")  # fmt: skip
    ap.add_argument("--max-batches", type=int, default=None,
                    help="stop each search after this many batches (resumable)")  # fmt: skip
    ap.add_argument("--oracles", nargs="*", choices=compare.ORACLES, default=list(compare.ORACLES),
                    help="the per-mass oracles to search and judge")  # fmt: skip
    args = ap.parse_args(argv)
    for name in ("selection_episodes", "per_bin_episodes", "test_episodes", "segments",
                 "max_batches"):  # fmt: skip
        if getattr(args, name) is not None and getattr(args, name) < 1:
            print(f"--{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    dirs = member_dirs(args.study, args.members, args.variant)
    try:
        # a variant's task is its members' (a sweep's config.toml is its base, before variants)
        cfg = vcfg.load((dirs[0] if args.variant else args.study) / "config.toml")
        if args.engine:
            cfg = vcfg.with_values(cfg, {"env.engine": args.engine})
        study = study_comparison(args.study, args.variant)
    except (OSError, vcfg.ConfigError) as e:
        print(f"{args.study}: {e}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    search_path = args.out / "search.json"
    chosen = json.loads(search_path.read_text()) if search_path.exists() else {}

    def save(c):
        search_path.write_text(json.dumps(c, indent=1) + "\n")
        done = [k for k in c if k != compare.PARTIAL]
        going = {k: v["state"]["batches"] for k, v in c.get(compare.PARTIAL, {}).items()}
        if going:  # a batch of a search in flight
            print(f"  searching {', '.join(f'{k} (batch {b})' for k, b in going.items())}: "
                  f"{len(done)} choices saved", flush=True)  # fmt: skip
        else:
            print(f"  chose {done[-1]}: {len(done)} choices saved", flush=True)

    searched = vcfg.with_values(cfg, {"env.engine": args.search_engine or cfg.env.engine})
    sel = episodes(searched, SELECTION_SEED, args.selection_episodes)
    per_bin = episodes(searched, PER_BIN_SEED, args.per_bin_episodes)
    test = episodes(cfg, TEST_SEED, args.test_episodes)
    start_k = study["best_constant"]["stiffness_n_per_m"]
    t0 = time.perf_counter()
    command = "python -m vicjax.verdict " + " ".join(argv if argv is not None else sys.argv[1:])
    # the twins' profiles come from the judging's engine, on the selection episodes
    sel_judged = sel if searched.env.engine == cfg.env.engine else episodes(
        cfg, SELECTION_SEED, args.selection_episodes)  # fmt: skip

    def judge_twins(members, mass):
        table, outs = twins(judge_members(dirs, sel_judged, None), members, test, mass)
        table = {"command": command, "date": date.today().isoformat(),
                 "engine": cfg.env.engine, **table}  # fmt: skip
        (args.out / "twins.json").write_text(json.dumps(table, indent=1) + "\n")
        outs |= {f"seed{x['seed']}.learned": x["outcomes"] for x in members}  # to pair them
        np.savez(args.out / "twin_outcomes.npz", mass=mass,
                 **{f"{k}.{m}": v[m] for k, v in outs.items() for m in OUTCOMES_SAVED})  # fmt: skip
        return table

    if args.twins_only:
        members = judge_members(dirs, test, None)
        mass = members[0]["outcomes"]["mass"]
        if any(not np.array_equal(m["outcomes"]["mass"], mass) for m in members):
            raise RuntimeError("the members were judged on different test episodes")
        md = twins_markdown(judge_twins(members, mass))
        print(md)
        return 0
    if args.search_only:
        compare.search_choices(sel, start_k, args.segments, args.bin_kg, per_bin, chosen, save,
                               tuple(args.oracles), args.pattern, args.max_batches)  # fmt: skip
        return 0
    res = compare.searched_baselines(sel, test, start_k, args.segments, args.bin_kg, per_bin,
                                     chosen, save, tuple(args.oracles), args.pattern,
                                     args.max_batches)  # fmt: skip
    mass = res["test_mass"]
    tests = dict(res["test"])
    tests["grid_constant"] = test.outcomes(start_k)
    members = judge_members(dirs, test, mass)
    baselines = {k: {m: v[m] for m in ("reward", "held", "success")} for k, v in tests.items()}
    c = res["chosen"]
    stiffness = {"constant": _k(c["constant"]["stiffness_n_per_m"]),
                 "schedule": _k(c["schedule"]["stiffness_n_per_m"]),
                 "grid_constant": _k(start_k)}  # fmt: skip
    out = {
        "command": command,
        "date": date.today().isoformat(),
        "engine": cfg.env.engine,
        "test_episodes": args.test_episodes,
        "selection_episodes": args.selection_episodes,
        "per_bin_episodes": args.per_bin_episodes,
        "bin_kg": args.bin_kg,
        "segments": args.segments,
        "oracles": args.oracles,
        "max_batches": args.max_batches,
        "chosen": c,
        "stiffness": stiffness,
        "baselines": {
            k: {m: float(np.mean(v[m])) for m in ("reward", "held", "success")}
            for k, v in baselines.items()
        },  # fmt: skip
        "ladder": ladder(tests),
        "summary": summary(members, baselines, mass),
        "stiffness_by_mass": stiffness_by_mass(members, c, mass, res["mass_edges"]),
        "peak_force_by_mass": peak_force_by_mass(members, tests, mass),
        "twins": judge_twins(members, mass),
        "judge_s": time.perf_counter() - t0,
    }
    np.savez(args.out / "test_outcomes.npz", mass=mass,
             **{f"{k}.{m}": v[m] for k, v in tests.items() for m in OUTCOMES_SAVED},
             **{f"seed{x['seed']}.{m}": x["outcomes"][m] for x in members
                for m in OUTCOMES_SAVED})  # fmt: skip
    (args.out / "verdict.json").write_text(json.dumps(out, indent=1) + "\n")
    plots.verdict_stiffness(out["stiffness_by_mass"], args.out / "stiffness_by_mass.png")
    md = markdown(out) + "\n\n" + twins_markdown(out["twins"])
    (args.out / "verdict.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
