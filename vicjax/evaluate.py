"""`python -m vicjax.evaluate RUN_DIR [--engine E] [--episodes N] [--checkpoint P] [--out D]`

Re-evaluates a run's checkpoint (its policy alone) with the greedy policy and writes the same
`eval.json` as training does (success overall and by mass bin, final distance), plus the
stiffness the policy chose per axis (mean per mass bin), a PNG of five episodes' TCP
trajectories against their goals (the thesis's Figure 5.9), a PNG of the per-axis distance to
the goal over each episode and a PNG of the chosen stiffness against time for light and heavy
cubes. `--video` renders a few of those greedy episodes with MuJoCo's offscreen renderer from
the very states the evaluation produced (`episodes.mp4`, and `episodes.gif` for READMEs), the
goal marked, the cube's mass and the chosen stiffness per axis in a side panel. Exits 2 with
one line on a bad run folder or checkpoint.

`--engine` judges the policy in another physics engine than it was trained in (sim-to-sim: a
policy trained in MJX judged in C MuJoCo, the reference simulator, or the other way): the
evaluation runs on that engine, on the same episodes (masses, starts, goals: they are drawn
from the run's seed, whatever the engine), `eval.json` names the engine, and `sim_to_sim.json`
puts both engines side by side on those episodes (success, held, final error per axis, per
mass bin, and the paired difference with its 95% CI), also printed as a table.

`--set env.key=value` (repeatable, TOML values) judges the policy on other episodes than it
trained on: exact masses (`env.mass_range=[4.0,4.0]`), masses outside training, another goal,
other tolerances; the fields that make up the policy's contract (its observation, its
controller, interface, law and stiffness map) are refused, naming the field
(`config.for_judging`). The resolved config judged goes to `eval_config.toml` beside eval.json.

`--constant A [A A]` judges the run's controller under one constant action (in [-1, 1], one
for every axis or one per axis) instead of its actor, on the same episodes: what that
controller can do at best or at a bound, beside what it learned.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import judging, plots, programs, render, rollouts, runner
from vicjax.env import ENGINES
from vicjax.trainer import BIN_NAMES, Evaluation, Policy, mass_bins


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m vicjax.evaluate", description=__doc__.split("\n")[0]
    )
    ap.add_argument("run_dir")
    ap.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="the physics engine to judge the policy in (default: the one it was trained in)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="env.KEY=VALUE",
        help="judge on other episodes: an [env] field that leaves the policy's contract alone",
    )
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--checkpoint", default=None, help="default: RUN_DIR/checkpoints/last.npz")
    ap.add_argument("--out", default=None, help="where eval.json and the PNGs go (default RUN_DIR)")
    ap.add_argument("--video", action="store_true", help="render episodes.mp4 and episodes.gif")
    ap.add_argument("--video-episodes", type=int, default=3, help="episodes in the video")
    ap.add_argument(
        "--constant",
        type=float,
        nargs="+",
        default=None,
        metavar="A",
        help="a constant action in [-1, 1] (one, or one per axis) instead of the actor",
    )
    ap.add_argument(
        "--baselines",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="random and best-constant baselines on the same episodes (default: train.baselines)",
    )
    args = ap.parse_args(argv)
    try:
        if args.episodes is not None and args.episodes < 1:
            raise vcfg.ConfigError(f"--episodes must be >= 1, got {args.episodes}")
        c = args.constant
        if c is not None and (len(c) not in (1, 3) or any(abs(a) > 1.0 for a in c)):
            raise vcfg.ConfigError(f"--constant takes 1 or 3 actions in [-1, 1], got {c}")
        run = runner.restore(args.run_dir, args.checkpoint)
        trained = run.config
        cfg = vcfg.for_judging(trained, args.set)
        if args.engine:
            cfg = vcfg.with_values(cfg, {"env.engine": args.engine})
        engine = cfg.env.engine
    except (vcfg.ConfigError, ckpt.CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    spec, hyper = cfg.spec(), cfg.hyper()
    progs = programs.for_run(spec)
    _, k_eval = runner.run_keys(cfg.train.seed)
    out = Path(args.out) if args.out else Path(args.run_dir)
    out.mkdir(parents=True, exist_ok=True)
    episodes = args.episodes or cfg.train.eval_episodes
    if args.constant is None:
        kind, action = Policy.LEARNED, None
    else:
        kind = Policy.CONSTANT
        action = np.broadcast_to(np.asarray(args.constant, np.float32), (spec.td3.act_dim,))
    pol = rollouts.policy(progs, kind, action)
    evs = rollouts.rounds(progs, run.actor, hyper, k_eval, episodes, pol)
    sums, ends = rollouts.summed(progs, evs)
    result = runner.eval_report(sums, cfg.env)
    result["trained_engine"] = trained.env.engine
    result["policy"] = "learned" if action is None else {"constant_action": action.tolist()}
    result["judged_with"] = list(args.set)
    (out / "eval_config.toml").write_text(vcfg.to_toml(cfg))
    if engine != trained.env.engine:
        # the same episodes in the engine it trained in (any --set kept)
        home = vcfg.with_values(cfg, {"env.engine": trained.env.engine})
        own = programs.for_run(home.spec())
        _, own_ends = rollouts.episodes(own, run.actor, home.hyper(), k_eval, episodes, pol)
        both = judging.side_by_side({trained.env.engine: own_ends, engine: ends})
        (out / "sim_to_sim.json").write_text(json.dumps(both, indent=2) + "\n")
        print(judging.side_by_side_table(both))
    if cfg.train.baselines if args.baselines is None else args.baselines:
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
    (out / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    written = [p.name for p in plots.episodes(ev, out=out, dt=spec.env.period)]
    if args.video:
        try:
            video = render.evaluation_video(
                progs.trainer.env.robot.mj_model, ev, spec.env.period, out / "episodes.mp4",
                out / "episodes.gif", episodes=args.video_episodes,
            )  # fmt: skip
        except render.RenderUnavailable as err:
            print(f"error: --video: {err}", file=sys.stderr)
            return 2
        written += ["episodes.mp4", "episodes.gif"]
        print(
            f"video: {video['frames']} frames of {video['episodes']} episodes, "
            f"{video['width']}x{video['height']}, {video['seconds']:.1f} s ({video['backend']})"
        )
    print(
        f"success {result['success_rate']:.3f} (held {result['held_rate']:.3f}) over "
        f"{result['episodes']} episodes on {engine}; wrote {out / 'eval.json'}, "
        f"{', '.join(written)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
