"""Training a run folder, the library half of `python -m vicjax.train`: `prepare` checks
everything that can fail on bad input before anything is written or compiled (the config,
the run folder, a checkpoint to resume from), `train` runs the chunks with a progress line,
appends one `metrics.csv` row and one TensorBoard record per chunk, writes atomic checkpoints
that hold everything needed to continue, and ends with the greedy evaluation (`eval.json`)
and the learning curves (`curves.png`, redrawn from the whole `metrics.csv` after a resume).

Over several processes (`vicjax.distributed`) every process computes and `procs.writer`
alone writes the run folder.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from pathlib import Path

import jax

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import distributed, judging, plots, programs, rollouts, runner
from vicjax.tb import SummaryWriter


class UsageError(ValueError):
    """A run folder that cannot be used as asked (nothing to resume, a run already there, a
    config that differs from the one resumed); the command line reports it in one line."""


def progress_line(done: int, total: int, row: dict, eta_s: float) -> str:
    width = 24
    filled = int(width * done / max(total, 1))
    bar = "#" * filled + "-" * (width - filled)
    return (
        f"[{bar}] {done}/{total} chunks | env steps {row['env_steps']:,} | "
        f"{row['env_steps_per_s']:,.0f} steps/s | success {row['success_rate']:.2f} "
        f"(held {row['held_rate']:.2f}) | "
        f"reward {row['episode_reward']:.1f} | left ~{_duration(eta_s)}"
    )


def _duration(s: float) -> str:
    s = max(0, int(round(s)))
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


def prepare(
    config: str | Path,
    overrides: list[str] | tuple[str, ...] = (),
    out: str | Path | None = None,
    resume: bool = False,
    writer: bool = True,
) -> tuple[vcfg.Config, Path, bool]:
    """Everything that can fail on bad input, before anything is written or compiled:
    (config, run folder, whether a checkpoint exists to resume from). The folder defaults to
    runs/<config name>. Only the writer asks whether a fresh run's folder is free (the others
    never write, and would see the writer's first files)."""
    cfg = vcfg.load(config, list(overrides))
    programs.device_mesh(cfg.spec(), cfg.train.devices)
    out = Path(out) if out else Path("runs") / Path(config).stem
    path = runner.checkpoint_path(out)
    if resume:
        saved = out / "config.toml"
        if not saved.is_file():
            raise UsageError(f"--resume: no run to continue in {out} (no config.toml)")
        prev = vcfg.load(saved)
        extended = dataclasses.replace(
            prev, train=dataclasses.replace(prev.train, iterations=cfg.train.iterations)
        )
        if extended != cfg:
            raise UsageError(
                f"--resume: the config differs from {saved} (only train.iterations may change)"
            )
        if path.exists():
            ckpt.read_meta(path)
        return cfg, out, path.exists()
    if writer and ((out / "config.toml").exists() or path.exists()):
        raise UsageError(f"{out} already holds a run: pass --resume, or choose another --out")
    return cfg, out, False


def train(
    cfg: vcfg.Config,
    out: Path,
    resume: bool,
    quiet: bool = False,
    procs: distributed.Processes = distributed.ONE,
) -> dict:
    """Trains, checkpoints and evaluates; every process computes, `procs.writer` writes."""
    writer = procs.writer
    log = (lambda *a: None) if quiet or not writer else (lambda *a: print(*a, flush=True))
    spec, hyper = cfg.spec(), cfg.hyper()
    progs = programs.for_run(spec, cfg.train.devices)
    total = rollouts.n_chunks(spec, cfg.train.iterations)
    k_init, k_eval = runner.run_keys(cfg.train.seed)

    t_start = time.perf_counter()
    if resume:
        restored = runner.restore(out, whole=True)
        ts, meta = restored.state, restored.meta
        start, wall_offset = int(meta["chunk"]) + 1, float(meta["wall_s"])
    else:
        ts, start, wall_offset = progs.init(k_init, hyper), 0, 0.0
    ts = progs.place(ts)

    metrics_path = out / "metrics.csv"
    if writer:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.toml").write_text(vcfg.to_toml(cfg))
        rows = []
        if resume and metrics_path.exists():
            with open(metrics_path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["chunk"]) < start]
        with open(metrics_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=runner.METRIC_COLUMNS)
            w.writeheader()
            w.writerows(rows)
        tb = SummaryWriter(out / "tb")

    log(f"compiling the training program ({spec.num_envs} environments) ...")
    t0 = time.perf_counter()
    progs = progs.compile(k_init, hyper)
    log(f"compiled in {progs.compile_s:.1f} s")
    compile_s = time.perf_counter() - t0

    t_loop = time.perf_counter()
    for c in rollouts.chunks(progs, ts, hyper, start, total):
        ts = c.state
        it = int(ts.iteration)
        row = runner.chunk_row(
            c.stats,
            chunk=c.index,
            iteration=it,
            spec=spec,
            wall_s=wall_offset + (time.perf_counter() - t_start),
            seconds=c.seconds,
        )
        if writer:
            with open(metrics_path, "a", newline="") as f:
                csv.DictWriter(f, fieldnames=runner.METRIC_COLUMNS).writerow(
                    {k: row[k] for k in runner.METRIC_COLUMNS}
                )
            cols = runner.METRIC_COLUMNS[4:]
            tb.scalars(row["env_steps"], {k: row[k] for k in cols if math.isfinite(row[k])})
        done = c.index + 1 - start
        eta = (time.perf_counter() - t_loop) / done * (total - c.index - 1)
        log(progress_line(c.index + 1, total, row, eta))
        if (c.index + 1) % cfg.train.checkpoint_every == 0 or c.index + 1 == total:
            meta = {"chunk": c.index, "iteration": it, "wall_s": row["wall_s"]}
            state = distributed.host(ts)  # every process takes part in gathering it
            if writer:
                ckpt.save(runner.checkpoint_path(out), state, {**meta, "seed": cfg.train.seed})
    train_s = time.perf_counter() - t_loop

    t_eval = time.perf_counter()
    sums = rollouts.evaluate(progs, ts.td3.actor, hyper, k_eval, cfg.train.eval_episodes)
    result = runner.eval_report(sums, cfg.env)
    if cfg.train.baselines:
        result["baselines"] = judging.baselines(
            progs, ts.td3.actor, hyper, k_eval, cfg.train.eval_episodes, cfg.train.baseline_grid
        )
    result.update(
        env_steps=int(ts.iteration) * spec.num_envs,
        iterations=int(ts.iteration),
        wall_s_total=wall_offset + (time.perf_counter() - t_start),
        wall_s_train=train_s,
        compile_s=compile_s,
        eval_s=time.perf_counter() - t_eval,
        device=str(jax.devices()[0].device_kind),
    )
    if writer:
        (out / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
        with open(metrics_path, newline="") as f:
            plots.training_curves(list(csv.DictReader(f)), out / "curves.png")
    if "baselines" in result:
        b = result["baselines"]
        log(
            f"baselines on the same episodes: random {b['random']['success']:.3f}, best "
            f"constant {b['best_constant']['success']:.3f} (K = "
            f"{', '.join(f'{k:.0f}' for k in b['best_constant']['stiffness_n_per_m'])} N/m); "
            f"learning gain {b['learning_gain']['success']['mean']:+.3f}; the exploring policy "
            f"{b['exploring']['success']:.3f} (greedy minus exploring "
            f"{b['greedy_minus_exploring']['success']['mean']:+.3f})"
        )
    log(
        f"eval: success {result['success_rate']:.3f} (held {result['held_rate']:.3f}) over "
        f"{result['episodes']} episodes; "
        f"by mass {json.dumps(result['success_by_mass'])}; wrote {out}"
    )
    return result
