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
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import config as vcfg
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
}
# Keys that change shapes, counts or code paths: each distinct value is its own program.
STRUCTURAL_KEYS = {
    "env.phase",
    "env.controller",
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
    """Every member of cfg's sweep: seeds x the grid's product, in the order written."""
    spec = dict(cfg.sweep)
    seeds = spec.pop("seeds", [cfg.train.seed])
    if not isinstance(seeds, list) or not seeds:
        raise vcfg.ConfigError("sweep.seeds must be a non-empty list of integers")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**31:
            raise vcfg.ConfigError(f"sweep.seeds entries must be integers in [0, 2^31), got {s!r}")
    grid = spec.pop("grid", {})
    if spec:
        raise vcfg.ConfigError(f"unknown key sweep.{next(iter(spec))} (allowed: seeds, grid)")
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
        if key in TRACED_KEYS:
            for v in values:
                if not _is_number(v):
                    raise vcfg.ConfigError(
                        f"sweep.grid.{key}: {v!r} is not numeric (a traced key takes numbers)"
                    )
    base = vcfg.from_dict(_as_raw(cfg))
    keys = list(grid)
    members = []
    for seed, combo in itertools.product(seeds, itertools.product(*(grid[k] for k in keys))):
        values = dict(zip(keys, combo, strict=True))
        overrides = [f"{k}={vcfg._toml_value(v)}" for k, v in values.items()]
        overrides.append(f"train.seed={seed}")
        member_cfg = vcfg.from_dict(_as_raw(base), overrides)
        members.append(Member(len(members), seed, values, member_cfg))
    return members


def _as_raw(cfg: vcfg.Config) -> dict:
    raw = {n: dataclasses.asdict(getattr(cfg, n)) for n in vcfg.SECTIONS}
    return {
        n: {k: list(v) if isinstance(v, tuple) else v for k, v in s.items()} for n, s in raw.items()
    }


def static_key(cfg: vcfg.Config):
    """Members with equal static keys share one program."""
    return (
        cfg.env_config(),
        cfg.td3_config(),
        cfg.td3.buffer_size,
        cfg.td3.warmup_steps,
        cfg.train.chunk,
        cfg.train.iterations,
        cfg.train.eval_episodes,
    )


def group(members: list[Member]) -> list[list[Member]]:
    groups: dict[Any, list[Member]] = {}
    for m in members:
        groups.setdefault(static_key(m.config), []).append(m)
    return list(groups.values())


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


class SweepPrograms:
    """One vmapped, jitted training program for a group of members that share static config."""

    def __init__(self, trainer: Trainer):
        self.trainer = trainer
        self.init = jax.jit(jax.vmap(trainer.init))
        self.chunk = jax.jit(jax.vmap(trainer.chunk, in_axes=(0, 0, None)), donate_argnums=0)
        self.eval_start = jax.jit(jax.vmap(trainer.eval_start))


def run_group(members: list[Member], log=print) -> list[list[dict]]:
    """Trains every member of one group at once; returns per-member lists of chunk rows and
    puts each member's deterministic evaluation in its last row."""
    trainer = make_trainer(members[0].config)
    progs = SweepPrograms(trainer)
    hyper = _stack([member_hyper(m.config) for m in members])
    keys = jnp.stack([jax.random.split(jax.random.PRNGKey(m.seed))[0] for m in members])
    eval_keys = jnp.stack([jax.random.split(jax.random.PRNGKey(m.seed))[1] for m in members])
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


def member_hyper(cfg: vcfg.Config) -> Hyper:
    """The traced hyperparameters of one member (what the vmapped program stacks)."""
    return Hyper(td3=cfg.td3_hparams(), env=cfg.env_params())


def write_outputs(
    out: Path, members: list[Member], rows: list[list[dict]], swept: list[str], wall: float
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
        json.dumps({"members": len(members), "wall_s": wall}, indent=2) + "\n"
    )


def plot_curves(out: Path, members: list[Member], rows: list[list[dict]], swept: list[str]):
    """Learning curves (episode reward, final distance per axis) with 95% confidence bands
    over seeds: members that differ only in their seed form one curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves: dict[str, list[list[dict]]] = {}
    for m, r in zip(members, rows, strict=True):
        label = ", ".join(f"{k.split('.')[1]}={m.values[k]}" for k in swept) or "run"
        curves.setdefault(label, []).append(r)
    panels = [
        ("episode_reward", "episode reward"),
        ("dist_x", "final |dx| (m)"),
        ("dist_y", "final |dy| (m)"),
        ("dist_z", "final |dz| (m)"),
    ]
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    for label, runs in curves.items():
        x = np.array([r["env_steps"] for r in runs[0]])
        for ax, (col, title) in zip(axes, panels, strict=True):
            y = np.array([[r[col] for r in run] for run in runs], dtype=float)
            mean = np.nanmean(y, axis=0)
            n = np.sum(np.isfinite(y), axis=0)
            sem = np.nanstd(y, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1)) if len(runs) > 1 else 0
            line = ax.plot(x, mean, label=f"{label} (n={len(runs)})")[0]
            ax.fill_between(
                x, mean - 1.96 * sem, mean + 1.96 * sem, color=line.get_color(), alpha=0.2
            )
            ax.set_title(title)
            ax.set_xlabel("env steps")
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("mean over seeds, shaded: 95% confidence interval")
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vicjax.sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    try:
        cfg = vcfg.load(args.config, args.set)
        members = expand(cfg)
    except vcfg.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    swept = list(cfg.sweep.get("grid", {}))
    groups = group(members)
    print(f"{len(members)} members in {len(groups)} program(s)", flush=True)
    t0 = time.perf_counter()
    all_rows: dict[int, list[dict]] = {}
    for gi, g in enumerate(groups):
        print(f"program {gi + 1}/{len(groups)}: {len(g)} members", flush=True)
        for m, r in zip(g, run_group(g), strict=True):
            all_rows[m.index] = r
    wall = time.perf_counter() - t0
    rows = [all_rows[m.index] for m in members]
    write_outputs(out, members, rows, swept, wall)
    (out / "config.toml").write_text(vcfg.to_toml(cfg))
    plot_curves(out, members, rows, swept)
    print(f"wrote {out / 'summary.csv'} ({len(members)} members, {wall:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
