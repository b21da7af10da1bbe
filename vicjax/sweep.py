"""`python -m vicjax.sweep --config PATH [--set section.key=value ...] [--out DIR]`

Hyperparameter and seed sweeps. The `[sweep]` section lists `seeds`, optional `variants`
(named tables of settings applied together) and a `grid` of `"section.key" = [values, ...]`;
every combination is one member. Which members share a program follows from the config's own
roles: members whose static spec and host settings are equal run as ONE jitted program that
`jax.vmap`s the whole training run over them, their `traced` settings (learning rates, noise,
the stiffness range, the mass range, the controller, ...) stacked; every other key splits them
into programs that compile side by side. DIR gets `summary.csv` (one row per member),
per-member metrics, and learning-curve plots with 95% confidence bands over seeds. After each
program DIR holds what is done so far; `--resume` skips every program whose members are all
there with the same resolved config, so a sweep cut off by a time limit goes on where it
stopped. Within a program, every `train.checkpoint_every` chunks the program's whole training
state (all its members) and its rows so far go to `DIR/partial/program_NNN.npz`, which
`--resume` continues from, exactly (the keys are in the state), and which is deleted once the
program's outputs are written: an hour-long program cut off loses at most that many chunks.
`--program N` (repeatable) runs only the N-th program of the sweep, counted from 1 in the
order the sweep lists them, so that a study longer than one sitting is done a program at a
time in whatever order fits; DIR's outputs then hold the members done so far (the other
programs' finished members are kept, with or without `--resume`).
Each member's final policy is saved as a run folder (`members/member_NNN/`) that
`python -m vicjax.evaluate` judges, on either engine.

Over several processes (`--coordinator HOST:PORT --num-processes N --process-id I`, or
`--cluster auto`; `vicjax.distributed`) the members are spread over every process's devices
(`train.devices` counts them all), each process trains its own share, and process 0 writes DIR.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import checkpoint as ckpt
from vicjax import compare, distributed, judging, parallel, plots, programs, rollouts, runner
from vicjax import config as vcfg
from vicjax.env.tasks import task_class
from vicjax.trainer import Hyper, make_trainer


@dataclasses.dataclass(frozen=True)
class Member:
    index: int
    seed: int
    values: dict  # swept key -> value
    config: vcfg.Config


def expand(cfg: vcfg.Config) -> list[Member]:
    """Every member of cfg's sweep: seeds x variants x the grid's product, in the order
    written. `variants` is an optional list of tables, each a `name` and "section.key" = value
    overrides applied together (settings that only make sense jointly, such as an interface
    with its own stiffness range). Each member's config is validated by the config module."""
    spec = dict(cfg.sweep)
    seeds = spec.pop("seeds", [cfg.train.seed])
    if not isinstance(seeds, list) or not seeds:
        raise vcfg.ConfigError("sweep.seeds must be a non-empty list of integers")
    grid = spec.pop("grid", {})
    variants = spec.pop("variants", None)
    if spec:
        raise vcfg.ConfigError(
            f"unknown key sweep.{next(iter(spec))} (allowed: seeds, grid, variants)"
        )
    variants = _check_variants(variants)
    if not isinstance(grid, dict):
        raise vcfg.ConfigError('sweep.grid must be a table of "section.key" = [values]')
    known = vcfg.fields()
    for key, vals in grid.items():
        if key not in known or key == "train.seed":
            raise vcfg.ConfigError(
                f"sweep.grid: unknown or unsweepable key {key!r} (seeds go in sweep.seeds; "
                f"keys: {', '.join(k for k in known if k != 'train.seed')})"
            )
        if not isinstance(vals, list) or not vals:
            raise vcfg.ConfigError(f"sweep.grid.{key} must be a non-empty list of values")
    keys = list(grid)
    members = []
    combos = itertools.product(seeds, variants, itertools.product(*(grid[k] for k in keys)))
    for seed, variant, combo in combos:
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise vcfg.ConfigError(f"sweep.seeds entries must be integers, got {seed!r}")
        values = dict(zip(keys, combo, strict=True))
        settings = {k: v for k, v in variant.items() if k != "name"}
        try:
            member_cfg = vcfg.with_values(cfg, {**settings, **values, "train.seed": seed})
        except vcfg.ConfigError as err:
            where = f"sweep variant {variant['name']!r}: " if variant else "sweep: "
            raise vcfg.ConfigError(f"{where}{err}") from None
        if variant:
            values = {"variant": variant["name"], **values}
        members.append(Member(len(members), seed, values, member_cfg))
    return members


def _check_variants(variants) -> list[dict]:
    if variants is None:
        return [{}]
    if not isinstance(variants, list) or not variants:
        raise vcfg.ConfigError("sweep.variants must be a non-empty list of tables")
    names = set()
    for i, v in enumerate(variants):
        if not isinstance(v, dict) or not isinstance(v.get("name"), str) or not v["name"]:
            raise vcfg.ConfigError(f"sweep.variants[{i}] must be a table with a string `name`")
        if v["name"] in names:
            raise vcfg.ConfigError(f"sweep.variants: duplicate name {v['name']!r}")
        names.add(v["name"])
        for key in v:
            if key != "name" and len(key.split(".")) != 2:
                raise vcfg.ConfigError(f'sweep.variants[{i}]: key {key!r} must be "section.key"')
    return variants


def swept_keys(cfg: vcfg.Config) -> list[str]:
    """The summary's columns that tell members apart (besides the seed)."""
    return (["variant"] if cfg.sweep.get("variants") else []) + list(cfg.sweep.get("grid", {}))


def program_key(cfg: vcfg.Config):
    """Members with equal keys share one program: the static spec and every host setting
    but the seed (which only picks the member's keys)."""
    return (cfg.spec(), cfg.host(seed=False))


def group(members: list[Member]) -> list[list[Member]]:
    groups: dict[Any, list[Member]] = {}
    for m in members:
        groups.setdefault(program_key(m.config), []).append(m)
    return list(groups.values())


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


@dataclasses.dataclass(frozen=True, eq=False)
class Group:
    """One program's members with their stacked hyperparameters and keys. With several
    devices the stacks are padded to a multiple of the device count by repeating the last
    member; `padding` says how many, and their results are dropped."""

    members: list[Member]
    progs: programs.Programs
    hyper: Hyper
    keys: jax.Array
    eval_keys: jax.Array
    padding: int = 0

    @property
    def config(self) -> vcfg.Config:
        """The group's shared settings (every member has the same spec and host settings)."""
        return self.members[0].config


def prepare(members: list[Member], env=None) -> Group:
    """The group's program and stacked inputs; `env` replaces the UR5 environment of the
    members' spec (a test's fake environment of the same shapes)."""
    if len({program_key(m.config) for m in members}) != 1:
        raise ValueError("a group's members must share one program key")  # pragma: no cover
    cfg = members[0].config
    devices = programs.devices_for(cfg.spec(), cfg.train.devices)
    stacked = members + [members[-1]] * (parallel.padded(len(members), len(devices)) - len(members))
    run_keys = [runner.run_keys(m.seed) for m in stacked]
    hyper = _stack([m.config.hyper() for m in stacked])
    keys = jnp.stack([k[0] for k in run_keys])
    eval_keys = jnp.stack([k[1] for k in run_keys])
    if env is None:
        progs = programs.for_members(cfg.spec(), devices)
    else:
        split = parallel.leading(parallel.mesh(devices, "members")) if len(devices) > 1 else None
        progs = programs.Programs(make_trainer(cfg.spec(), env=env), members=True, sharding=split)
    if progs.sharding is not None:
        hyper, keys, eval_keys = jax.device_put((hyper, keys, eval_keys), progs.sharding)
    return Group(members, progs, hyper, keys, eval_keys, len(stacked) - len(members))


def compile_group(g: Group) -> programs.Programs:
    """A group's programs compiled ahead of time (threads compile several groups at once)."""
    return g.progs.compile(g.keys, g.hyper)


def partial_path(out: Path, g: Group) -> Path:
    """Where a program's state in progress is kept (named by its first member)."""
    return out / "partial" / f"program_{g.members[0].index:03d}.npz"


def _partial_configs(g: Group) -> list[str]:
    return [vcfg.to_toml(m.config) for m in g.members]


def load_partial(path: Path, g: Group, progs: programs.Programs):
    """(state, rows, next chunk, wall so far) from a program's partial checkpoint, or None if
    there is none or it was written for other members or settings."""
    if not path.exists():
        return None
    # the traced init (a compiled program cannot be traced again), for its shapes only
    template = jax.eval_shape(g.progs.init, g.keys, g.hyper)
    try:
        ts, meta = ckpt.load(path, template)
    except ckpt.CheckpointError:
        return None
    written = meta.get("configs") or []
    if len(written) != len(g.members) or not all(
        vcfg.same(t, m.config) for t, m in zip(written, g.members, strict=True)
    ):
        return None
    ts = progs.put(jax.tree.map(jnp.asarray, ts))
    return ts, meta["rows"], int(meta["chunk"]) + 1, float(meta["wall_s"])


def run_group(
    g: Group,
    log=print,
    compiled: programs.Programs | None = None,
    partial: Path | None = None,
    writer: bool = True,
) -> tuple[list[list[dict]], dict | None, Any]:
    """Trains every member of one group at once; returns per-member lists of chunk rows, each
    member's greedy evaluation in its last row, the group's comparison (the precision lift's
    `compare.compare` with train.baselines on, else None) and the members' final actors
    (stacked along a leading member axis). With `partial` (a path) the program goes on from
    the state saved there, if it is this program's, and saves its state there every
    `train.checkpoint_every` chunks (the writer writes; every process gathers)."""
    progs = compiled or g.progs
    cfg = g.config
    spec = progs.spec
    total = rollouts.n_chunks(spec, cfg.train.iterations)
    t0 = time.perf_counter()
    found = load_partial(partial, g, progs) if partial is not None else None
    if found is not None:
        ts, rows, start, wall0 = found
        log(f"  going on from chunk {start + 1}/{total} ({partial})")
    else:
        ts, start, wall0 = progs.init(g.keys, g.hyper), 0, 0.0
        rows = [[] for _ in g.members]
    for c in rollouts.chunks(progs, ts, g.hyper, start, total):
        ts = c.state
        wall = wall0 + time.perf_counter() - t0
        iterations = distributed.host(ts.iteration)  # (members may live on other processes)
        for i in range(len(g.members)):
            rows[i].append(
                runner.chunk_row(
                    runner.member(c.stats, i),
                    chunk=c.index,
                    iteration=int(iterations[i]),
                    spec=spec,
                    wall_s=wall,
                    seconds=c.seconds,
                )
            )
        log(
            f"  chunk {c.index + 1}/{total}: mean success "
            f"{np.nanmean([r[-1]['success_rate'] for r in rows]):.2f}, {wall:.0f} s"
        )
        last = c.index + 1 == total
        if partial is not None and not last and (c.index + 1) % cfg.train.checkpoint_every == 0:
            state = distributed.host(ts)  # every process takes part in gathering it
            if writer:
                partial.parent.mkdir(parents=True, exist_ok=True)
                meta = {"chunk": c.index, "wall_s": wall, "rows": rows}
                ckpt.save(partial, state, {**meta, "configs": _partial_configs(g)})
    rows, comparison = judge(g, progs, ts.td3.actor, rows)
    return rows, comparison, ts.td3.actor


def judge(g: Group, progs: programs.Programs, actor, rows: list[list[dict]]):
    """The members' final evaluation (`actor` stacked along the member axis): the greedy
    policy on each member's evaluation episodes, with the baselines (train.baselines) or the
    precision lift's comparison, written into each member's last row (a copy: `rows` is not
    changed). Returns (rows, comparison or None). Training ends with it, and `--rejudge` runs
    it again on saved policies."""
    cfg = g.config
    spec = progs.spec
    rows = [[*r[:-1], dict(r[-1])] for r in rows]
    n_eval = cfg.train.eval_episodes
    sums = rollouts.evaluate(progs, actor, g.hyper, g.eval_keys, n_eval)
    base = comparison = None
    by_return = task_class(spec.env.phase, spec.env.task).comparison == "return"
    if cfg.train.baselines and by_return:
        # every member on the first member's episodes, against the constants, the per-mass
        # oracle, fixed and random on the same ones, by the task's return
        comparison = compare.compare(
            progs, actor, g.hyper, g.eval_keys[0], n_eval, cfg.train.baseline_grid
        )
    elif cfg.train.baselines:
        base = judging.baselines(
            progs, actor, g.hyper, g.eval_keys, n_eval, cfg.train.baseline_grid
        )
    for i in range(len(g.members)):
        s = runner.summarise(runner.member(sums, i))
        if base is not None:
            gain = base["learning_gain"]["success"]
            # in return too: where the best constant already succeeds (or fixed ignores its
            # action) the success gain cannot be positive, the return gain can (issue 33)
            gain_r = base["learning_gain"]["reward"]
            rows[i][-1].update(
                eval_random_success_rate=base["random"]["success"][i],
                eval_best_constant_success_rate=base["best_constant"]["success"][i],
                eval_best_constant_reward=base["best_constant"]["reward"][i],
                best_constant_stiffness=json.dumps(base["best_constant"]["stiffness_n_per_m"][i]),
                learning_gain=gain["mean"][i],
                learning_gain_ci95_low=gain["ci95"][0][i],
                learning_gain_ci95_high=gain["ci95"][1][i],
                learning_gain_reward=gain_r["mean"][i],
                learning_gain_reward_ci95_low=gain_r["ci95"][0][i],
                learning_gain_reward_ci95_high=gain_r["ci95"][1][i],
            )
        if comparison is not None:
            c = comparison["members"][i]
            for name in ("best_constant", "oracle"):
                gain = c["gain"][name]["reward"]["all"]
                rows[i][-1].update(
                    {
                        f"eval_{name}_reward": comparison[name]["reward"],
                        f"gain_vs_{name}": gain["mean"],
                        f"gain_vs_{name}_ci95_low": gain["ci95"][0],
                        f"gain_vs_{name}_ci95_high": gain["ci95"][1],
                    }
                )
        rows[i][-1]["eval_success_rate"] = s["success_rate"]
        rows[i][-1]["eval_held_rate"] = s["held_rate"]
        rows[i][-1]["eval_episode_reward"] = s["episode_reward"]
        rows[i][-1]["eval_final_distance_m"] = s["final_distance_m"]
        rows[i][-1]["eval_overshoot_m"] = s["overshoot_m"]
        rows[i][-1]["eval_settle_steps"] = s["settle_steps"]
    return rows, comparison


def write_outputs(
    out: Path,
    members: list[Member],
    rows: list[list[dict]],
    swept: list[str],
    wall: float,
    compile_wall: float = float("nan"),
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "members").mkdir(exist_ok=True)
    for m, r in zip(members, rows, strict=True):
        with open(out / "members" / f"member_{m.index:03d}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=runner.METRIC_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(r)
        rec = {"config": vcfg.to_toml(m.config), "rows": r}
        (out / _record(m)).write_text(json.dumps(rec) + "\n")
    with open(out / "summary.csv", "w", newline="") as f:
        cols = [
            "member",
            "seed",
            *swept,
            "success_rate",
            "held_rate",
            "episode_reward",
            "eval_success_rate",
            "eval_held_rate",
            "eval_random_success_rate",
            "eval_best_constant_success_rate",
            "best_constant_stiffness",
            "learning_gain",
            "learning_gain_ci95_low",
            "learning_gain_ci95_high",
            "learning_gain_reward",
            "learning_gain_reward_ci95_low",
            "learning_gain_reward_ci95_high",
            "eval_final_distance_m",
            "eval_overshoot_m",
            "eval_settle_steps",
            "eval_episode_reward",
            "eval_best_constant_reward",
            "gain_vs_best_constant",
            "gain_vs_best_constant_ci95_low",
            "gain_vs_best_constant_ci95_high",
            "eval_oracle_reward",
            "gain_vs_oracle",
            "gain_vs_oracle_ci95_low",
            "gain_vs_oracle_ci95_high",
            "env_steps",
        ]
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for m, r in zip(members, rows, strict=True):
            last = r[-1]
            swept_values = {
                k: json.dumps(m.values[k]) if isinstance(m.values[k], list) else m.values[k]
                for k in swept
            }
            row = {"member": m.index, "seed": m.seed, **swept_values}
            # the rest of the columns come from the member's last row (blank where a
            # setting left them out, e.g. the baselines with train.baselines = false)
            row.update({k: last.get(k, "") for k in cols[len(row) :]})
            w.writerow(row)
    (out / "sweep.json").write_text(
        json.dumps(
            {
                "members": len(members),
                "wall_s": wall,
                "compile_wall_s": compile_wall,
                "device": jax.devices()[0].device_kind,
            },
            indent=2,
        )
        + "\n"
    )


def _record(m: Member) -> Path:
    return Path("members") / f"member_{m.index:03d}.json"


def policy_dir(m: Member) -> Path:
    """The member's saved policy: a run folder (config.toml, checkpoints/last.npz) with the
    actor alone, for `python -m vicjax.evaluate`."""
    return Path("members") / f"member_{m.index:03d}"


def load_done(out: Path, members: list[Member]) -> dict[int, list[dict]]:
    """The rows of the members already done in `out` whose resolved config is this one's."""
    done = {}
    for m in members:
        path = out / _record(m)
        if path.exists():
            rec = json.loads(path.read_text())
            if vcfg.same(rec["config"], m.config):
                done[m.index] = rec["rows"]
    return done


def finish(out: Path, g: Group, rows, comparison, actors, all_rows: dict, writer, say, save=True):
    """A judged program's members into `all_rows`, and (the writer) their final policies
    (run folders `vicjax.evaluate` reads; `save`), its comparison JSON and figure."""
    for i, (m, r) in enumerate(zip(g.members, rows, strict=True)):
        all_rows[m.index] = r
        if writer and save:
            meta = {"iteration": r[-1]["iteration"], "chunk": r[-1]["chunk"], "seed": m.seed}
            runner.save_policy(out / policy_dir(m), m.config, runner.member(actors, i), meta)
    if comparison is not None and writer:
        out.mkdir(parents=True, exist_ok=True)
        comparison["member_index"] = [m.index for m in g.members]
        comparison["member_values"] = [{"seed": m.seed, **m.values} for m in g.members]
        name = f"comparison_{g.members[0].index:03d}.json"
        (out / name).write_text(json.dumps(comparison, indent=1) + "\n")
        plots.comparison_stiffness(
            comparison,
            compare.by_variant(comparison),
            out / f"stiffness_by_mass_{g.members[0].index:03d}.png",
            g.progs.spec.env.period,
        )
        say(compare.table(comparison))


def rejudge(out: Path, groups: list[Group], all_rows: dict, writer: bool, say) -> int:
    """Judges the saved final policies of the programs done in `out` again under this
    version's evaluation (no training): each member's actor from its run folder, on its own
    evaluation episodes, as the training's end would have. Returns how many programs."""
    n = 0
    for g in groups:
        if not all(m.index in all_rows for m in g.members):
            continue
        saved = [runner.restore(out / policy_dir(m)).actor for m in g.members]
        actors = _stack(saved + saved[-1:] * g.padding)  # padded as `prepare` pads the hyper
        if g.progs.sharding is not None:
            actors = jax.device_put(actors, g.progs.sharding)
        say(f"judging program {g.members[0].index:03d} again: {len(g.members)} saved policies")
        rows, comparison = judge(g, g.progs, actors, [all_rows[m.index] for m in g.members])
        finish(out, g, rows, comparison, None, all_rows, writer, say, save=False)
        n += 1
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vicjax.sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default=None)
    ap.add_argument("--compile-threads", type=int, default=4, help="programs compiled side by side")
    ap.add_argument("--resume", action="store_true", help="keep the programs already done in --out")
    ap.add_argument(
        "--rejudge",
        action="store_true",
        help="judge the saved policies of the programs done in --out again (no training)",
    )
    ap.add_argument(
        "--program",
        type=int,
        action="append",
        default=[],
        metavar="N",
        help="run only the N-th program (from 1; repeatable); the others are left as they are",
    )
    distributed.add_arguments(ap)
    args = ap.parse_args(argv)
    try:
        procs = distributed.initialize(args)
        cfg = vcfg.load(args.config, args.set)
        members = expand(cfg)
        groups = [prepare(g) for g in group(members)]
        bad = [n for n in args.program if not 1 <= n <= len(groups)]
        if bad:
            raise vcfg.ConfigError(
                f"--program {bad[0]}: this sweep has {len(groups)} program(s), numbered 1 to "
                f"{len(groups)}"
            )
    except (vcfg.ConfigError, distributed.UsageError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    writer = procs.writer  # process 0 writes every file; every process computes
    say = (lambda *a: print(*a, flush=True)) if writer else (lambda *a: None)
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    swept = swept_keys(cfg)
    say(f"{len(members)} members in {len(groups)} program(s)")
    if args.program:
        groups = [g for n, g in enumerate(groups, 1) if n in args.program]
        say(f"only program(s) {', '.join(map(str, sorted(set(args.program))))}")
    all_rows: dict[int, list[dict]] = {}
    if args.resume or args.rejudge:
        all_rows = load_done(out, members)
    elif args.program:
        # the other programs' finished members stay in the outputs; the chosen ones run afresh
        chosen = {m.index for g in groups for m in g.members}
        all_rows = {i: r for i, r in load_done(out, members).items() if i not in chosen}
    if args.rejudge:
        n = rejudge(out, groups, all_rows, writer, say)
        done = [m for m in members if m.index in all_rows]
        if writer and done:
            before = json.loads((out / "sweep.json").read_text())
            write_outputs(
                out, done, [all_rows[m.index] for m in done], swept,
                before.get("wall_s", float("nan")), before.get("compile_wall_s", float("nan")),
            )  # fmt: skip
        say(f"judged {n} program(s) again in {out}")
        return 0
    kept = [g for g in groups if not all(m.index in all_rows for m in g.members)]
    if len(kept) < len(groups):
        say(f"resuming: {len(groups) - len(kept)} program(s) already done in {out}")
    groups = kept
    # the walls of the calls before this one, so sweep.json sums the whole sweep's
    before = json.loads((out / "sweep.json").read_text()) if all_rows else {}
    wall0, compile0 = before.get("wall_s", 0.0), before.get("compile_wall_s", 0.0)
    for gi, g in enumerate(groups):
        if g.padding:
            say(
                f"program {gi + 1}: {len(g.members)} members padded to "
                f"{len(g.members) + g.padding} for train.devices (the last member repeated; "
                "the repeats are dropped from the outputs)"
            )
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max(1, min(len(groups), args.compile_threads))) as pool:
        compiled = list(pool.map(compile_group, groups))
    say(f"compiled {len(groups)} program(s) in {time.perf_counter() - t0:.0f} s")
    compile_wall = compile0 + time.perf_counter() - t0
    for gi, (g, c) in enumerate(zip(groups, compiled, strict=True)):
        say(f"program {gi + 1}/{len(groups)}: {len(g.members)} members")
        partial = partial_path(out, g)
        if not args.resume and writer:
            partial.unlink(missing_ok=True)
        group_rows, comparison, actors = run_group(
            g, log=say, compiled=c, partial=partial, writer=writer
        )
        finish(out, g, group_rows, comparison, distributed.host(actors), all_rows, writer, say)
        if writer:  # what is done so far survives an interrupted sweep
            done = [m for m in members if m.index in all_rows]
            wall = wall0 + time.perf_counter() - t0
            write_outputs(out, done, [all_rows[m.index] for m in done], swept, wall, compile_wall)
            partial.unlink(missing_ok=True)
            if partial.parent.exists() and not any(partial.parent.iterdir()):
                partial.parent.rmdir()
    wall = wall0 + time.perf_counter() - t0
    done = [m for m in members if m.index in all_rows]  # all of them unless --program
    rows = [all_rows[m.index] for m in done]
    if writer:
        write_outputs(out, done, rows, swept, wall, compile_wall)
        (out / "config.toml").write_text(vcfg.to_toml(cfg))
        plots.sweep_curves(out, done, rows, swept)
    say(f"wrote {out / 'summary.csv'} ({len(done)} of {len(members)} members, {wall:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
