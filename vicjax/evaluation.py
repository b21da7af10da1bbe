"""Judging a saved run again, the library half of `python -m vicjax.evaluate`: `judge`
restores a run's policy (`runner.restore`), applies the judging overrides that leave the
policy's contract alone (`config.for_judging`), runs the greedy policy (or one constant
action) on the run's evaluation episodes in the engine asked for, and, where that is not the
engine it trained in, the same episodes in its own engine beside them (sim-to-sim). `write`
puts `eval.json`, `eval_config.toml`, `sim_to_sim.json` and the episode plots (and, asked,
the rendered video) in a folder. Bad input raises `config.ConfigError` or
`checkpoint.CheckpointError`, naming it, before anything compiles.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vicjax import config as vcfg
from vicjax import judging, plots, programs, render, rollouts, runner
from vicjax.trainer import BIN_NAMES, Evaluation, Policy, mass_bins


class Judged(NamedTuple):
    """A judged run: `result` is eval.json's content; `rounds` every round's evaluation, in
    order (a run of few environments is judged in many rounds); `episodes` the first round's
    (its frames feed the plots and the video)."""

    result: dict
    config: vcfg.Config
    rounds: tuple[Evaluation, ...]
    progs: programs.Programs
    sim_to_sim: dict | None
    period: float  # s of the law's step: the plots' and the video's time axis

    @property
    def episodes(self) -> Evaluation:
        return self.rounds[0]


def stiffness_by_mass(ev: Evaluation) -> dict:
    """Mean chosen stiffness (N/m) per axis over the steps of first episodes, per mass bin."""
    live = np.asarray(ev.live, float)
    bins = np.asarray(mass_bins(ev.mass))
    k = np.asarray(ev.frames.stiffness)
    out = {}
    for b, name in enumerate(BIN_NAMES):
        w = live * bins[None, :, b]
        if w.sum() > 0:
            out[name] = [float((k[..., a] * w).sum() / w.sum()) for a in range(3)]
    return out


def judge(
    run_dir: str | Path,
    *,
    checkpoint: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    engine: str | None = None,
    episodes: int | None = None,
    constant: list[float] | None = None,
    baselines: bool | None = None,
    sim_to_sim: bool = True,
) -> Judged:
    """The run's policy (or `constant`, one action or one per axis in [-1, 1]) on its
    evaluation episodes, in `engine` (default: the one it trained in), under `overrides`
    (`env.KEY=VALUE`); with the random and best-constant baselines where `baselines` (default
    the run's `train.baselines`). `sim_to_sim=False` skips the same episodes in the engine it
    trained in (an MJX-trained policy judged in C MuJoCo on a CPU, where MJX's own judging
    would cost hours; its GPU judging, on the same episodes, stands beside it instead)."""
    if episodes is not None and episodes < 1:
        raise vcfg.ConfigError(f"--episodes must be >= 1, got {episodes}")
    c = constant
    if c is not None and (len(c) not in (1, 3) or any(abs(a) > 1.0 for a in c)):
        raise vcfg.ConfigError(f"--constant takes 1 or 3 actions in [-1, 1], got {c}")
    run = runner.restore(run_dir, checkpoint)
    trained = run.config
    cfg = vcfg.for_judging(trained, list(overrides))
    if engine:
        cfg = vcfg.with_values(cfg, {"env.engine": engine})
    spec, hyper = cfg.spec(), cfg.hyper()
    progs = programs.for_run(spec)
    _, k_eval = runner.run_keys(cfg.train.seed)
    episodes = episodes or cfg.train.eval_episodes
    if constant is None:
        kind, action = Policy.LEARNED, None
    else:
        kind = Policy.CONSTANT
        action = np.broadcast_to(np.asarray(constant, np.float32), (spec.td3.act_dim,))
    pol = rollouts.policy(progs, kind, action)
    evs = rollouts.rounds(progs, run.actor, hyper, k_eval, episodes, pol)
    sums, ends = rollouts.summed(progs, evs)
    result = runner.eval_report(sums, cfg.env)
    result["trained_engine"] = trained.env.engine
    result["policy"] = "learned" if action is None else {"constant_action": action.tolist()}
    result["judged_with"] = list(overrides)
    both = None
    if sim_to_sim and cfg.env.engine != trained.env.engine:
        # the same episodes in the engine it trained in (any override kept)
        home = vcfg.with_values(cfg, {"env.engine": trained.env.engine})
        own = programs.for_run(home.spec())
        _, own_ends = rollouts.episodes(own, run.actor, home.hyper(), k_eval, episodes, pol)
        both = judging.side_by_side({trained.env.engine: own_ends, cfg.env.engine: ends})
    if cfg.train.baselines if baselines is None else baselines:
        result["baselines"] = judging.baselines(
            progs, run.actor, hyper, k_eval, episodes, cfg.train.baseline_grid
        )
    # what the judged episodes looked like: the first round's (a second run of the program
    # only for the plots doubled the cost of a judging in MJX on a CPU)
    ev = evs[0]
    result.update(
        checkpoint=str(run.checkpoint),
        iteration=int(run.meta["iteration"]),
        env_steps=int(run.meta["iteration"]) * spec.num_envs,
        stiffness_by_mass_n_per_m=stiffness_by_mass(ev),
    )
    return Judged(
        result=result, config=cfg, rounds=tuple(evs), progs=progs, sim_to_sim=both,
        period=spec.env.period,
    )  # fmt: skip


def write(judged: Judged, out: str | Path) -> list[str]:
    """eval.json, eval_config.toml, sim_to_sim.json (when judged in another engine) and the
    episode plots into `out`; the names of the plots written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "eval_config.toml").write_text(vcfg.to_toml(judged.config))
    if judged.sim_to_sim is not None:
        (out / "sim_to_sim.json").write_text(json.dumps(judged.sim_to_sim, indent=2) + "\n")
    (out / "eval.json").write_text(json.dumps(judged.result, indent=2) + "\n")
    return [p.name for p in plots.episodes(judged.episodes, out=out, dt=judged.period)]


def video(judged: Judged, out: str | Path, episodes: int = 3) -> dict:
    """episodes.mp4 and episodes.gif of the first `episodes` judged episodes, rendered from
    the states the evaluation produced; raises `render.RenderUnavailable` without OpenGL."""
    out = Path(out)
    return render.evaluation_video(
        judged.progs.trainer.env.robot.mj_model, judged.episodes, judged.period,
        out / "episodes.mp4", out / "episodes.gif", episodes=episodes,
    )  # fmt: skip
