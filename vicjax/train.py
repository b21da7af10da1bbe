"""`python -m vicjax.train --config PATH [--set section.key=value ...] [--out DIR] [--resume]`

The thin host loop around the jitted training chunks of `vicjax.trainer`: it validates the
config before anything compiles, writes the resolved `config.toml`, runs the chunks with a
progress line (env steps/s, success rate), appends one `metrics.csv` row and one TensorBoard
record per chunk, writes atomic checkpoints that hold everything needed to continue, resumes
from the last one with `--resume`, and ends with a deterministic evaluation in `eval.json`.
Bad input (config, overrides, checkpoint) exits with status 2 and one line naming it.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import parallel
from vicjax.tb import SummaryWriter
from vicjax.trainer import MASS_BINS, ChunkStats, Trainer, TrainState, make_trainer

METRIC_COLUMNS = (
    "chunk",
    "iteration",
    "env_steps",
    "wall_s",
    "env_steps_per_s",
    "episodes",
    "episode_reward",
    "success_rate",
    "dist_x",
    "dist_y",
    "dist_z",
    "final_distance_m",
    "dropped_rate",
    "diverged_rate",
    "success_1_2kg",
    "success_2_3kg",
    "success_3_4kg",
    "critic_loss",
    "actor_loss",
    "q_mean",
)
BIN_NAMES = ("[1,2)", "[2,3)", "[3,4]")


class UsageError(ValueError):
    """Bad command-line input; reported in one line with exit status 2."""


def summarise(stats: ChunkStats) -> dict[str, float]:
    """Means over the episodes (and updates) that a chunk's sums counted; NaN where none."""
    s = jax.device_get(stats)
    n = float(s.episodes)
    u = float(s.updates)

    def per_episode(x):
        return float(x) / n if n > 0 else float("nan")

    def per_update(x):
        return float(x) / u if u > 0 else float("nan")

    out = {
        "episodes": n,
        "episode_reward": per_episode(s.returns),
        "success_rate": per_episode(s.successes),
        "dist_x": per_episode(s.final_dist[0]),
        "dist_y": per_episode(s.final_dist[1]),
        "dist_z": per_episode(s.final_dist[2]),
        "final_distance_m": per_episode(s.final_norm),
        "dropped_rate": per_episode(s.dropped),
        "diverged_rate": per_episode(s.diverged),
        "critic_loss": per_update(s.critic_loss),
        "actor_loss": per_update(s.actor_loss),
        "q_mean": per_update(s.q_mean),
    }
    for i, key in enumerate(("success_1_2kg", "success_2_3kg", "success_3_4kg")):
        nb = float(s.bin_episodes[i])
        out[key] = float(s.bin_successes[i]) / nb if nb > 0 else float("nan")
    return out


def add_stats(a: ChunkStats, b: ChunkStats) -> ChunkStats:
    return jax.tree.map(lambda x, y: x + y, a, b)


class Programs:
    """The jitted entry points of one trainer, compiled once each. When the trainer's batches
    are sharded, the environment batch is spread over the same mesh and everything else is
    replicated."""

    def __init__(self, trainer: Trainer):
        self.trainer = trainer
        self.init = jax.jit(trainer.init)
        self.chunk = jax.jit(trainer.chunk, donate_argnums=0)
        self.eval_start = jax.jit(trainer.eval_start)

    def place(self, ts: TrainState) -> TrainState:
        """ts laid out over the mesh (unchanged without one)."""
        split = self.trainer.batch_sharding
        if split is None:
            return ts
        rep = parallel.replicated(split.mesh)
        learner = jax.device_put(ts._replace(env=None, episodes=None), rep)
        return learner._replace(
            env=jax.device_put(ts.env, split), episodes=jax.device_put(ts.episodes, split)
        )

    def evaluate(self, ts: TrainState, hyper, key, episodes: int) -> dict:
        """Deterministic policy, fresh episodes: the first episode of every environment,
        in rounds of num_envs until at least `episodes` have been counted."""
        tr = self.trainer
        rounds = math.ceil(episodes / tr.num_envs)
        total = None
        for k in jax.random.split(key, rounds):
            # copy: the chunk donates its input, and ts must survive evaluation
            ev = self.place(self.eval_start(jax.tree.map(jnp.copy, ts), k, hyper))
            for _ in range(tr.eval_chunks):
                ev, stats = self.chunk(ev, hyper, False)
                total = stats if total is None else add_stats(total, stats)
        s = summarise(total)
        by_mass = {}
        t = jax.device_get(total)
        lo, hi = tr.config.env.mass_range
        for i, name in enumerate(BIN_NAMES):
            blo, bhi = MASS_BINS[i]
            if float(t.bin_episodes[i]) > 0 and lo <= bhi and hi >= blo:
                by_mass[name] = float(t.bin_successes[i]) / float(t.bin_episodes[i])
        return {
            "episodes": int(s["episodes"]),
            "success_rate": s["success_rate"],
            "success_by_mass": by_mass,
            "final_distance_m": s["final_distance_m"],
            "final_distance_axes_m": [s["dist_x"], s["dist_y"], s["dist_z"]],
            "episode_reward": s["episode_reward"],
            "dropped_rate": s["dropped_rate"],
            "diverged_rate": s["diverged_rate"],
        }


def _progress(done: int, total: int, row: dict) -> str:
    width = 24
    filled = int(width * done / max(total, 1))
    bar = "#" * filled + "-" * (width - filled)
    return (
        f"[{bar}] {done}/{total} chunks | env steps {row['env_steps']:,} | "
        f"{row['env_steps_per_s']:,.0f} steps/s | success {row['success_rate']:.2f} | "
        f"reward {row['episode_reward']:.1f}"
    )


def _ckpt_path(out: Path) -> Path:
    return out / "checkpoints" / "last.npz"


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m vicjax.train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, help="TOML file with [env], [td3], [train]")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a config value, in TOML syntax (repeatable)",
    )
    ap.add_argument("--out", default=None, help="run folder (default: runs/<config name>)")
    ap.add_argument("--resume", action="store_true", help="continue from DIR's last checkpoint")
    return ap.parse_args(argv)


def prepare(args) -> tuple[vcfg.Config, Path, dict | None]:
    """Everything that can fail on bad input, before anything is written or compiled."""
    cfg = vcfg.load(args.config, args.set)
    device_mesh(cfg)
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    meta = None
    if args.resume:
        saved = out / "config.toml"
        if not saved.is_file():
            raise UsageError(f"--resume: no run to continue in {out} (no config.toml)")
        prev = vcfg.load(saved)
        if _with_iterations(prev, cfg) != cfg:
            raise UsageError(
                f"--resume: the config differs from {saved} (only train.iterations may change)"
            )
        path = _ckpt_path(out)
        if path.exists():
            meta = ckpt.read_meta(path)
    elif (out / "config.toml").exists() or _ckpt_path(out).exists():
        raise UsageError(f"{out} already holds a run: pass --resume, or choose another --out")
    return cfg, out, meta


def _with_iterations(prev: vcfg.Config, cfg: vcfg.Config) -> vcfg.Config:
    """prev with cfg's train.iterations: a resumed run may be extended, nothing else."""
    return dataclasses.replace(
        prev, train=dataclasses.replace(prev.train, iterations=cfg.train.iterations)
    )


def device_mesh(cfg: vcfg.Config):
    """The mesh that `train.devices` asks for, or None for one device; refuses requests the
    machine or the batch sizes cannot meet (a ConfigError naming the field)."""
    try:
        devices = parallel.resolve(cfg.train.devices)
    except parallel.DeviceError as err:
        raise vcfg.ConfigError(str(err)) from None
    if len(devices) == 1:
        return None
    n = len(devices)
    for field, v in (("env.num_envs", cfg.env.num_envs), ("td3.batch_size", cfg.td3.batch_size)):
        if v % n:
            raise vcfg.ConfigError(
                f"{field} ({v}) must be a multiple of the {n} devices of train.devices"
            )
    return parallel.mesh(devices, "envs")


def make_programs(cfg: vcfg.Config) -> Programs:
    """The run's programs, spread over `train.devices` devices when that is more than one."""
    m = device_mesh(cfg)
    return Programs(make_trainer(cfg, batch_sharding=None if m is None else parallel.leading(m)))


def run(cfg: vcfg.Config, out: Path, meta: dict | None, quiet: bool = False) -> dict:
    progs = make_programs(cfg)
    trainer = progs.trainer
    hyper = trainer.hyper()
    n_chunks = math.ceil(cfg.train.iterations / cfg.train.chunk)
    key = jax.random.PRNGKey(cfg.train.seed)
    k_init, k_eval = jax.random.split(key)

    t_start = time.perf_counter()
    template = jax.eval_shape(progs.init, k_init, hyper)
    if meta is not None:
        ts, meta = ckpt.load(_ckpt_path(out), template)
        ts = progs.place(jax.tree.map(jnp.asarray, ts))
        start_chunk = int(meta["chunk"]) + 1
        wall_offset = float(meta["wall_s"])
    else:
        ts = progs.place(progs.init(k_init, hyper))
        start_chunk = 0
        wall_offset = 0.0

    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(vcfg.to_toml(cfg))
    metrics_path = out / "metrics.csv"
    rows = []
    if meta is not None and metrics_path.exists():
        with open(metrics_path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["chunk"]) < start_chunk]
    with open(metrics_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=METRIC_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    tb = SummaryWriter(out / "tb")

    compile_s = None
    t_loop = time.perf_counter()
    for c in range(start_chunk, n_chunks):
        t0 = time.perf_counter()
        ts, stats = progs.chunk(ts, hyper, True)
        row = summarise(stats)
        it = int(ts.iteration)
        t1 = time.perf_counter()
        if compile_s is None:
            compile_s = t1 - t0
        row.update(
            chunk=c,
            iteration=it,
            env_steps=it * trainer.num_envs,
            wall_s=wall_offset + (t1 - t_start),
            env_steps_per_s=cfg.train.chunk * trainer.num_envs / (t1 - t0),
        )
        with open(metrics_path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=METRIC_COLUMNS).writerow(
                {k: row[k] for k in METRIC_COLUMNS}
            )
        tb.scalars(
            row["env_steps"], {k: row[k] for k in METRIC_COLUMNS[4:] if math.isfinite(row[k])}
        )
        if not quiet:
            print(_progress(c + 1, n_chunks, row), flush=True)
        if (c + 1) % cfg.train.checkpoint_every == 0 or c + 1 == n_chunks:
            ckpt.save(
                _ckpt_path(out),
                ts,
                {"chunk": c, "iteration": it, "wall_s": row["wall_s"], "seed": cfg.train.seed},
            )
    train_s = time.perf_counter() - t_loop

    t_eval = time.perf_counter()
    result = progs.evaluate(ts, hyper, k_eval, cfg.train.eval_episodes)
    result.update(
        env_steps=int(ts.iteration) * trainer.num_envs,
        iterations=int(ts.iteration),
        wall_s_total=wall_offset + (time.perf_counter() - t_start),
        wall_s_train=train_s,
        first_chunk_s_including_compile=compile_s,
        eval_s=time.perf_counter() - t_eval,
        device=str(jax.devices()[0].device_kind),
    )
    (out / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    if not quiet:
        print(
            f"eval: success {result['success_rate']:.3f} over {result['episodes']} episodes; "
            f"by mass {json.dumps(result['success_by_mass'])}; wrote {out}",
            flush=True,
        )
    return result


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        cfg, out, meta = prepare(args)
    except (vcfg.ConfigError, ckpt.CheckpointError, UsageError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        run(cfg, out, meta)
    except ckpt.CheckpointError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
