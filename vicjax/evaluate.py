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
`--no-sim-to-sim` leaves the home engine out (an MJX-trained policy judged in C MuJoCo on a
CPU, where MJX's own 1024 episodes would take hours).

`--set env.key=value` (repeatable, TOML values) judges the policy on other episodes than it
trained on: exact masses (`env.mass_range=[4.0,4.0]`), masses outside training, another goal,
other tolerances; the fields that make up the policy's contract (its observation, its
controller, interface, law and stiffness map) are refused, naming the field
(`config.for_judging`). The resolved config judged goes to `eval_config.toml` beside eval.json.

`--constant A [A A]` judges the run's controller under one constant action (in [-1, 1], one
for every axis or one per axis) instead of its actor, on the same episodes: what that
controller can do at best or at a bound, beside what it learned.

The thin command line around `vicjax.evaluation` (`judge`, `write`, `video`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import evaluation, judging, render
from vicjax.env import ENGINES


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
    ap.add_argument(
        "--sim-to-sim",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="with --engine, the same episodes in the engine it trained in too (default: on)",
    )
    args = ap.parse_args(argv)
    try:
        judged = evaluation.judge(
            args.run_dir, checkpoint=args.checkpoint, overrides=args.set, engine=args.engine,
            episodes=args.episodes, constant=args.constant, baselines=args.baselines,
            sim_to_sim=args.sim_to_sim,
        )  # fmt: skip
    except (vcfg.ConfigError, ckpt.CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(args.run_dir)
    written = evaluation.write(judged, out)
    if judged.sim_to_sim is not None:
        print(judging.side_by_side_table(judged.sim_to_sim))
    if args.video:
        try:
            video = evaluation.video(judged, out, args.video_episodes)
        except render.RenderUnavailable as err:
            print(f"error: --video: {err}", file=sys.stderr)
            return 2
        written += ["episodes.mp4", "episodes.gif"]
        print(
            f"video: {video['frames']} frames of {video['episodes']} episodes, "
            f"{video['width']}x{video['height']}, {video['seconds']:.1f} s ({video['backend']})"
        )
    r = judged.result
    print(
        f"success {r['success_rate']:.3f} (held {r['held_rate']:.3f}) over "
        f"{r['episodes']} episodes on {judged.config.env.engine}; wrote {out / 'eval.json'}, "
        f"{', '.join(written)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
