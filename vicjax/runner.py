"""What a training run records and how it is read back, shared by every command-line job.

Owns the per-chunk metric row (`METRIC_COLUMNS`, `summarise`, `chunk_row`), the `eval.json`
report (`eval_report`), a run's keys (`run_keys`), a sweep member's slice (`member`), and
`restore(run_dir)`, the one checkpoint loader (a whole training state to resume, or the policy
alone), with `save_policy`. The programs are `vicjax.programs`; running them,
`vicjax.rollouts`; judging against baselines, `vicjax.judging`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import programs
from vicjax.td3 import td3_init
from vicjax.trainer import (
    BIN_NAMES,
    MASS_BINS,
    ChunkStats,
    EpisodeSums,
    TrainSpec,
    TrainState,
)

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
    *(f"success_{b}" for b in BIN_NAMES),
    "held_rate",
    *(f"held_{b}" for b in BIN_NAMES),
    "overshoot_m",
    "settle_steps",
    "critic_loss",
    "actor_loss",
    "q_mean",
)
CHECKPOINT = Path("checkpoints") / "last.npz"


# ---- statistics -------------------------------------------------------------------------------
def summarise(stats: ChunkStats | EpisodeSums) -> dict[str, float]:
    """Means over the episodes (and updates) that a chunk's or an evaluation's sums counted;
    NaN where none. The actor loss is a mean over the delayed actor updates only."""
    s = jax.device_get(stats)
    e = s.episodes if isinstance(s, ChunkStats) else s
    n = float(e.episodes)

    def mean(x, count):
        return float(x) / float(count) if float(count) > 0 else float("nan")

    out = {
        "episodes": n,
        "episode_reward": mean(e.returns, n),
        "success_rate": mean(e.successes, n),
        "dist_x": mean(e.final_dist[0], n),
        "dist_y": mean(e.final_dist[1], n),
        "dist_z": mean(e.final_dist[2], n),
        "final_distance_m": mean(e.final_norm, n),
        "dropped_rate": mean(e.dropped, n),
        "diverged_rate": mean(e.diverged, n),
    }
    for i, name in enumerate(BIN_NAMES):
        out[f"success_{name}"] = mean(e.bin_successes[i], e.bin_episodes[i])
    out["held_rate"] = mean(e.held, n)
    for i, name in enumerate(BIN_NAMES):
        out[f"held_{name}"] = mean(e.bin_held[i], e.bin_episodes[i])
    out["overshoot_m"] = mean(e.overshoot, n)
    out["settle_steps"] = mean(e.settle_steps, e.held)
    if isinstance(s, ChunkStats):
        u = s.learner
        out["critic_loss"] = mean(u.critic_loss, u.updates)
        out["actor_loss"] = mean(u.actor_loss, u.actor_updates)
        out["q_mean"] = mean(u.q_mean, u.updates)
    return out


def member(tree, i: int):
    """Member i of a stacked (vmapped) pytree."""
    return jax.tree.map(lambda x: x[i], tree)


def chunk_row(stats: ChunkStats, *, chunk: int, iteration: int, spec: TrainSpec, wall_s, seconds):
    row = summarise(stats)
    row.update(
        chunk=chunk,
        iteration=iteration,
        env_steps=iteration * spec.num_envs,
        wall_s=wall_s,
        env_steps_per_s=spec.chunk * spec.num_envs / seconds,
    )
    return row


def eval_report(sums: EpisodeSums, env) -> dict:
    """The `eval.json` fields of an evaluation under the config's [env] section `env`: the
    physics engine, the thesis's success (within the radius at some step) and the stricter held
    success, overall and by the mass bins that overlap the run's mass range; overshoot,
    settling, final distance, reward, dropped and diverged."""
    s = summarise(sums)
    lo, hi = env.mass_range
    bins = [
        name
        for name, (blo, bhi) in zip(BIN_NAMES, MASS_BINS, strict=True)
        if lo <= bhi and hi >= blo and math.isfinite(s[f"success_{name}"])
    ]
    return {
        "engine": env.engine,
        "episodes": int(s["episodes"]),
        "success_rate": s["success_rate"],
        "success_by_mass": {name: s[f"success_{name}"] for name in bins},
        "held_rate": s["held_rate"],
        "held_by_mass": {name: s[f"held_{name}"] for name in bins},
        "overshoot_m": s["overshoot_m"],
        "settle_steps": s["settle_steps"],
        "final_distance_m": s["final_distance_m"],
        "final_distance_axes_m": [s["dist_x"], s["dist_y"], s["dist_z"]],
        "episode_reward": s["episode_reward"],
        "dropped_rate": s["dropped_rate"],
        "diverged_rate": s["diverged_rate"],
    }


def run_keys(seed: int):
    """(init key, evaluation key) of a run's seed: the same split everywhere."""
    k_init, k_eval = jax.random.split(jax.random.PRNGKey(seed))
    return k_init, k_eval


# ---- restoring a run ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Restored:
    config: vcfg.Config
    checkpoint: Path
    meta: dict
    actor: Any  # the policy's parameters
    state: TrainState | None = None  # the whole training state (whole=True)


def checkpoint_path(run_dir: Path) -> Path:
    return Path(run_dir) / CHECKPOINT


def save_policy(run_dir, cfg: vcfg.Config, actor, meta: dict) -> Path:
    """A run folder that holds a policy alone: the resolved `config.toml` and a checkpoint with
    only the actor's parameters (under the training state's own names, `td3.actor.*`), which
    `restore(run_dir)` and so `python -m vicjax.evaluate` read as they read a training run's.
    `meta` needs the "iteration" the policy was trained for. A sweep saves each member's."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.toml").write_text(vcfg.to_toml(cfg))
    path = checkpoint_path(run_dir)
    ckpt.save(path, {"td3": {"actor": actor}}, meta)
    return path


def restore(run_dir, checkpoint=None, *, whole: bool = False) -> Restored:
    """A run folder's config and checkpoint (default its last): the policy alone, or with
    whole=True the entire training state to continue from. ConfigError / CheckpointError
    name what is wrong."""
    run_dir = Path(run_dir)
    cfg = vcfg.load(run_dir / "config.toml")
    path = Path(checkpoint) if checkpoint else checkpoint_path(run_dir)
    spec, hyper = cfg.spec(), cfg.hyper()
    k_init, _ = run_keys(cfg.train.seed)
    if whole:
        template = jax.eval_shape(programs.for_run(spec, cfg.train.devices).init, k_init, hyper)
        ts, meta = ckpt.load(path, template)
        ts = jax.tree.map(jnp.asarray, ts)
        return Restored(cfg, path, meta, ts.td3.actor, ts)
    template = jax.eval_shape(lambda k: td3_init(k, spec.td3).actor, k_init)
    actor, meta = ckpt.load(path, template, prefix="td3.actor")
    return Restored(cfg, path, meta, jax.tree.map(jnp.asarray, actor))
