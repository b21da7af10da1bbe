"""`python -m vicjax.sweep --config PATH [--set section.key=value ...] [--out DIR]`

Hyperparameter and seed sweeps. The `[sweep]` section lists `seeds` and a grid of
`"section.key" = [values, ...]`; every combination is one member. Keys whose values are traced
floats (learning rates, tau, noise, the stiffness range, xi, the mass range, ...) vary inside
ONE jitted program that `jax.vmap`s the whole training run over members; structural keys
(controller, interface, observation mode, network widths, ...) split the members into variants
that run as separate programs in the same command. DIR gets `summary.csv` (one row per member),
per-member metrics, and learning-curve plots with 95% confidence bands over seeds.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import config as vcfg
from vicjax import parallel
from vicjax.dynamics import CONTROLLERS
from vicjax.train import METRIC_COLUMNS, summarise
from vicjax.trainer import Hyper, Trainer, make_trainer

# Keys a sweep may vary inside one vmapped program: they only reach Hyper (traced floats).
TRACED_KEYS = {
    "td3.lr",
    "td3.actor_lr",
    "td3.critic_lr",
    "td3.gamma",
    "td3.tau",
    "td3.explore_noise",
    "td3.target_noise",
    "td3.target_noise_clip",
    "env.mass_range",
    "env.k_range",
    "env.k_fixed",
    "env.k_rot",
    "env.xi",
    "env.m_d",
    "env.k_ad",
    "env.d_max",
    "env.success_dist",
    "env.axis_tol",
    "env.drop_dist",
    "env.controller",  # names; traced as an index into dynamics.CONTROLLERS
}
# Traced keys whose values are names rather than numbers: the allowed names.
TRACED_CHOICES = {"env.controller": CONTROLLERS}
# Keys that change shapes, counts or code paths: each distinct value is its own program.
STRUCTURAL_KEYS = {
    "env.phase",
    "env.interface",
    "env.obs",
    "env.goal",
    "td3.actor_hidden",
    "td3.critic_hidden",
    "td3.reward_norm",
    "td3.policy_delay",
    "td3.batch_size",
    "td3.updates_per_iteration",
}


@dataclasses.dataclass(frozen=True)
class Member:
    index: int
    seed: int
    values: dict  # swept key -> value
    config: vcfg.Config


def _is_number(v) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, int | float):
        return math.isfinite(v)
    if isinstance(v, list | tuple):
        return len(v) > 0 and all(_is_number(x) for x in v)
    return False


def expand(cfg: vcfg.Config) -> list[Member]:
    """Every member of cfg's sweep: seeds x variants x the grid's product, in the order
    written. `variants` is an optional list of tables, each a `name` and "section.key" = value
    overrides applied together (settings that only make sense jointly, such as an interface
    with its own stiffness range); members of different variants may share a program."""
    spec = dict(cfg.sweep)
    seeds = spec.pop("seeds", [cfg.train.seed])
    if not isinstance(seeds, list) or not seeds:
        raise vcfg.ConfigError("sweep.seeds must be a non-empty list of integers")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**31:
            raise vcfg.ConfigError(f"sweep.seeds entries must be integers in [0, 2^31), got {s!r}")
    grid = spec.pop("grid", {})
    variants = spec.pop("variants", None)
    if spec:
        raise vcfg.ConfigError(
            f"unknown key sweep.{next(iter(spec))} (allowed: seeds, grid, variants)"
        )
    variants = _check_variants(variants)
    if not isinstance(grid, dict):
        raise vcfg.ConfigError('sweep.grid must be a table of "section.key" = [values]')
    for key, values in grid.items():
        if key not in TRACED_KEYS | STRUCTURAL_KEYS:
            raise vcfg.ConfigError(
                f"sweep.grid: unknown or unsweepable key {key!r} (traced: "
                f"{', '.join(sorted(TRACED_KEYS))}; structural: "
                f"{', '.join(sorted(STRUCTURAL_KEYS))})"
            )
        if not isinstance(values, list) or not values:
            raise vcfg.ConfigError(f"sweep.grid.{key} must be a non-empty list of values")
        if key in TRACED_CHOICES:
            for v in values:
                if v not in TRACED_CHOICES[key]:
                    raise vcfg.ConfigError(
                        f"sweep.grid.{key}: {v!r} is not one of {list(TRACED_CHOICES[key])}"
                    )
        elif key in TRACED_KEYS:
            for v in values:
                if not _is_number(v):
                    raise vcfg.ConfigError(
                        f"sweep.grid.{key}: {v!r} is not numeric (a traced key takes numbers)"
                    )
    base = vcfg.from_dict(vcfg.as_raw(cfg))
    keys = list(grid)
    members = []
    combos = itertools.product(seeds, variants, itertools.product(*(grid[k] for k in keys)))
    for seed, variant, combo in combos:
        values = dict(zip(keys, combo, strict=True))
        settings = {k: v for k, v in variant.items() if k != "name"}
        overrides = [f"{k}={vcfg._toml_value(v)}" for k, v in {**settings, **values}.items()]
        overrides.append(f"train.seed={seed}")
        try:
            member_cfg = vcfg.from_dict(vcfg.as_raw(base), overrides)
        except vcfg.ConfigError as err:
            where = f"sweep variant {variant['name']!r}: " if variant else ""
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


def traced_controller(members: list[Member]) -> bool:
    """Whether the controller is swept, and so traced rather than compiled in."""
    return any("env.controller" in m.values for m in members)


def static_key(cfg: vcfg.Config, controller_traced: bool = False):
    """Members with equal static keys share one program."""
    env_cfg = cfg.env_config()
    if controller_traced:
        env_cfg = dataclasses.replace(env_cfg, controller=CONTROLLERS[0])
    return (
        env_cfg,
        cfg.td3_config(),
        cfg.td3.buffer_size,
        cfg.td3.warmup_steps,
        cfg.train.chunk,
        cfg.train.iterations,
        cfg.train.eval_episodes,
    )


def group(members: list[Member]) -> list[list[Member]]:
    groups: dict[Any, list[Member]] = {}
    traced = traced_controller(members)
    for m in members:
        groups.setdefault(static_key(m.config, traced), []).append(m)
    return list(groups.values())


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


class SweepPrograms:
    """One vmapped, jitted training program for a group of members that share static config.
    With a sharding (over a mesh's "members" axis), every output keeps the members split."""

    def __init__(self, trainer: Trainer, sharding=None):
        self.trainer = trainer
        self.sharding = sharding
        out = {} if sharding is None else {"out_shardings": sharding}
        self.init = jax.jit(jax.vmap(trainer.init), **out)
        self.chunk = jax.jit(jax.vmap(trainer.chunk, in_axes=(0, 0, None)), donate_argnums=0, **out)
        self.eval_start = jax.jit(jax.vmap(trainer.eval_start), **out)


class Compiled(NamedTuple):
    """A group's programs compiled ahead of time for its members' shapes."""

    init: Any
    chunk: Any
    eval_start: Any
    compile_s: float


@dataclasses.dataclass(frozen=True, eq=False)
class Group:
    """One program's members with their stacked hyperparameters and keys. With several
    devices the stacks are padded to a multiple of the device count by repeating the last
    member; `padding` says how many, and their results are dropped."""

    members: list[Member]
    progs: SweepPrograms
    hyper: Hyper
    keys: jax.Array
    eval_keys: jax.Array
    padding: int = 0


def prepare(members: list[Member]) -> Group:
    traced = traced_controller(members)
    try:
        devices = parallel.resolve(members[0].config.train.devices)
    except parallel.DeviceError as err:
        raise vcfg.ConfigError(str(err)) from None
    stacked = members + [members[-1]] * (parallel.padded(len(members), len(devices)) - len(members))
    seeds = [jax.random.split(jax.random.PRNGKey(m.seed)) for m in stacked]
    hyper = _stack([member_hyper(m.config, traced) for m in stacked])
    keys = jnp.stack([k[0] for k in seeds])
    eval_keys = jnp.stack([k[1] for k in seeds])
    sharding = None
    if len(devices) > 1:
        sharding = parallel.leading(parallel.mesh(devices, "members"))
        hyper, keys, eval_keys = jax.device_put((hyper, keys, eval_keys), sharding)
    return Group(
        members=members,
        progs=SweepPrograms(make_trainer(members[0].config), sharding),
        hyper=hyper,
        keys=keys,
        eval_keys=eval_keys,
        padding=len(stacked) - len(members),
    )


def compile_group(g: Group) -> Compiled:
    """XLA-compiles a group's programs without running them (threads can do several groups at
    once: compilation is CPU work, and the GPU machine has many cores)."""
    t0 = time.perf_counter()
    ts = jax.eval_shape(g.progs.init, g.keys, g.hyper)
    if g.progs.sharding is not None:
        ts = jax.tree.map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=g.progs.sharding), ts
        )
    init = g.progs.init.lower(g.keys, g.hyper).compile()
    chunk = g.progs.chunk.lower(ts, g.hyper, True).compile()
    eval_start = g.progs.eval_start.lower(ts, g.eval_keys, g.hyper).compile()
    return Compiled(init, chunk, eval_start, time.perf_counter() - t0)


def run_group(
    members: list[Member] | Group, log=print, compiled: Compiled | None = None
) -> list[list[dict]]:
    """Trains every member of one group at once; returns per-member lists of chunk rows and
    puts each member's deterministic evaluation in its last row."""
    g = members if isinstance(members, Group) else prepare(members)
    members, hyper, keys, eval_keys = g.members, g.hyper, g.keys, g.eval_keys
    trainer = g.progs.trainer
    progs = compiled or g.progs
    cfg = members[0].config
    n_chunks = math.ceil(cfg.train.iterations / cfg.train.chunk)
    t0 = time.perf_counter()
    ts = progs.init(keys, hyper)
    rows: list[list[dict]] = [[] for _ in members]
    for c in range(n_chunks):
        tc = time.perf_counter()
        ts, stats = progs.chunk(ts, hyper, True)
        jax.block_until_ready(stats)
        now = time.perf_counter()
        for i in range(len(members)):
            row = summarise(jax.tree.map(lambda x, i=i: x[i], stats))
            it = int(ts.iteration[i])
            row.update(
                chunk=c,
                iteration=it,
                env_steps=it * trainer.num_envs,
                wall_s=now - t0,
                env_steps_per_s=cfg.train.chunk * trainer.num_envs / (now - tc),
            )
            rows[i].append(row)
        log(
            f"  chunk {c + 1}/{n_chunks}: mean success "
            f"{np.nanmean([r[-1]['success_rate'] for r in rows]):.2f}, {now - t0:.0f} s"
        )
    # evaluation: same compiled chunk, learning off, one episode of every environment
    ev = progs.eval_start(jax.tree.map(jnp.copy, ts), eval_keys, hyper)
    total = None
    for _ in range(trainer.eval_chunks):
        ev, stats = progs.chunk(ev, hyper, False)
        total = stats if total is None else jax.tree.map(lambda a, b: a + b, total, stats)
    for i in range(len(members)):
        s = summarise(jax.tree.map(lambda x, i=i: x[i], total))
        rows[i][-1]["eval_success_rate"] = s["success_rate"]
        rows[i][-1]["eval_episode_reward"] = s["episode_reward"]
        rows[i][-1]["eval_final_distance_m"] = s["final_distance_m"]
    return rows


def member_hyper(cfg: vcfg.Config, controller_traced: bool = False) -> Hyper:
    """The traced hyperparameters of one member (what the vmapped program stacks)."""
    env = cfg.env_params()
    if controller_traced:
        env = env._replace(controller=jnp.int32(CONTROLLERS.index(cfg.env.controller)))
    return Hyper(td3=cfg.td3_hparams(), env=env)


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
            w = csv.DictWriter(f, fieldnames=METRIC_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(r)
    with open(out / "summary.csv", "w", newline="") as f:
        cols = [
            "member",
            "seed",
            *swept,
            "success_rate",
            "episode_reward",
            "eval_success_rate",
            "eval_final_distance_m",
            "env_steps",
        ]
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for m, r in zip(members, rows, strict=True):
            last = r[-1]
            row = {
                "member": m.index,
                "seed": m.seed,
                **{
                    k: json.dumps(m.values[k]) if isinstance(m.values[k], list) else m.values[k]
                    for k in swept
                },
                "success_rate": last["success_rate"],
                "episode_reward": last["episode_reward"],
                "eval_success_rate": last["eval_success_rate"],
                "eval_final_distance_m": last["eval_final_distance_m"],
                "env_steps": last["env_steps"],
            }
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


def plot_curves(out: Path, members: list[Member], rows: list[list[dict]], swept: list[str]):
    """Learning curves (episode reward, final distance per axis) with 95% confidence bands
    over seeds: members that differ only in their seed form one curve. One figure per variant
    (`learning_curves_<variant>.png`) when the sweep has variants, else `learning_curves.png`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_variant: dict[str, dict[str, list[list[dict]]]] = {}
    for m, r in zip(members, rows, strict=True):
        label = ", ".join(f"{k.split('.')[-1]}={m.values[k]}" for k in swept if k != "variant")
        by_variant.setdefault(m.values.get("variant", ""), {}).setdefault(
            label or "run", []
        ).append(r)
    panels = [
        ("episode_reward", "episode reward"),
        ("dist_x", "final |dx| (m)"),
        ("dist_y", "final |dy| (m)"),
        ("dist_z", "final |dz| (m)"),
    ]
    written = []
    for variant, curves in by_variant.items():
        fig, axes = plt.subplots(1, 4, figsize=(18, 4))
        for label, runs in curves.items():
            x = np.array([r["env_steps"] for r in runs[0]])
            for ax, (col, title) in zip(axes, panels, strict=True):
                y = np.array([[r[col] for r in run] for run in runs], dtype=float)
                mean = np.nanmean(y, axis=0)
                n = np.sum(np.isfinite(y), axis=0)
                sem = (
                    np.nanstd(y, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1)) if len(runs) > 1 else 0
                )
                line = ax.plot(x, mean, label=f"{label} (n={len(runs)})")[0]
                ax.fill_between(
                    x, mean - 1.96 * sem, mean + 1.96 * sem, color=line.get_color(), alpha=0.2
                )
                ax.set_title(title)
                ax.set_xlabel("env steps per member")
                ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        head = f"{variant}: " if variant else ""
        fig.suptitle(f"{head}mean over seeds, shaded: 95% confidence interval")
        fig.tight_layout()
        name = f"learning_curves_{variant}.png" if variant else "learning_curves.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vicjax.sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default=None)
    ap.add_argument("--compile-threads", type=int, default=4, help="programs compiled side by side")
    args = ap.parse_args(argv)
    try:
        cfg = vcfg.load(args.config, args.set)
        members = expand(cfg)
    except vcfg.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    swept = swept_keys(cfg)
    try:
        groups = [prepare(g) for g in group(members)]
    except vcfg.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"{len(members)} members in {len(groups)} program(s)", flush=True)
    for gi, g in enumerate(groups):
        if g.padding:
            print(
                f"program {gi + 1}: {len(g.members)} members padded to "
                f"{len(g.members) + g.padding} for train.devices (the last member repeated; "
                "the repeats are dropped from the outputs)",
                flush=True,
            )
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max(1, min(len(groups), args.compile_threads))) as pool:
        compiled = list(pool.map(compile_group, groups))
    compile_wall = time.perf_counter() - t0
    print(f"compiled {len(groups)} program(s) in {compile_wall:.0f} s", flush=True)
    all_rows: dict[int, list[dict]] = {}
    for gi, (g, c) in enumerate(zip(groups, compiled, strict=True)):
        print(f"program {gi + 1}/{len(groups)}: {len(g.members)} members", flush=True)
        for m, r in zip(g.members, run_group(g, compiled=c), strict=True):
            all_rows[m.index] = r
        # what is done so far survives an interrupted sweep
        done = [m for m in members if m.index in all_rows]
        rows_done = [all_rows[m.index] for m in done]
        write_outputs(out, done, rows_done, swept, time.perf_counter() - t0, compile_wall)
    wall = time.perf_counter() - t0
    rows = [all_rows[m.index] for m in members]
    write_outputs(out, members, rows, swept, wall, compile_wall)
    (out / "config.toml").write_text(vcfg.to_toml(cfg))
    plot_curves(out, members, rows, swept)
    print(f"wrote {out / 'summary.csv'} ({len(members)} members, {wall:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
