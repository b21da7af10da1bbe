"""`python -m vicjax.pick --approach RUN_DIR --lift RUN_DIR [--episodes N] [--out FILE] [--video]`

The full pick: a trained approach policy brings the open gripper to the cube, a scripted grasp
closes it there, and a trained lift policy lifts the cube to the lift goal. Reports full-task
success by cube-mass bin, and each stage's success, as JSON (default `pick.json` in the lift
run's folder), and each episode's mass and cause beside it (`pick_episodes.csv`).

Owns the chaining only; both policies come from their runs' checkpoints and both stages run in
their runs' own environments (phase, interface, controller, control period), with `episodes`
environments side by side. The cube's mass is the lift episode's; the approach episode uses the
same mass, so the arm meets the same cube it lifts.

Both stages run to their time limits (env.end_on_success off; `load_policy`). The approach
succeeds when the gripper has settled at the grasp point: within its success radius for its
last hold_steps steps (its "held" success; a first pass through the radius, the thesis's
success, ends up to 25 mm off, more than the fingers' clearance, see
results/pick_study/REPORT.md). The scripted grasp succeeds where the approach succeeded with
the TCP laterally inside the fingers' clearance around the cube (an open finger's travel
minus the cube's half size): then the cube is grasped at rest where the approach left it,
the fingers squeezing, and the lift episode starts from there.

Each episode ends in one cause (`CAUSES`, in this order of precedence): the approach missed
(not settled within its radius at its end), the grasp point lay outside the fingers' clearance, the
cube dropped or the simulation diverged during the lift, the lift timed out without reaching
its goal, or success. Slip, the growth of the cube's offset from the TCP over the lift
beyond SLIP_M without a drop, is reported beside them, with the lift's "held" success.

`--video` renders the first few whole picks (approach, then the lift where the grasp
succeeded) from the states the pick produced, next to `pick.json` as `.mp4` and `.gif`.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import render, runner
from vicjax.td3 import td3_act
from vicjax.trainer import BIN_NAMES, Hyper, Trainer, first_episodes, make_trainer, mass_bins

CAUSES = ("success", "missed_approach", "outside_clearance", "dropped", "diverged", "timeout")
SLIP_M = 0.005  # m the cube may move in the fingers over a lift before it counts as slipping


class LoadedPolicy(NamedTuple):
    trainer: Trainer  # the run's spec with `num_envs` environments side by side
    actor: Any  # the checkpoint's actor parameters
    hyper: Hyper
    iteration: int


def load_policy(run_dir: Path, num_envs: int) -> LoadedPolicy:
    """A run's policy in its own environment with `num_envs` side by side, its episodes run to
    their time limit (env.end_on_success off), as both stages of the pick are: the thesis
    success (a first arrival) is the same either way, and the held success (still within the
    radius at the end) only then says where the stage left the arm and the cube."""
    run = runner.restore(run_dir)
    settings = {"env.num_envs": num_envs, "env.end_on_success": False}
    wide = vcfg.with_values(run.config, settings)
    return LoadedPolicy(
        make_trainer(wide.spec()), run.actor, wide.hyper(), int(run.meta["iteration"])
    )


def _greedy(env, state, actor, params):
    """(success, TCP position where each first episode ended (B, 3), the Episode with its
    frames)."""

    def record(s, action, nxt):
        return env.frames(nxt, action, params)

    ep = first_episodes(env, lambda o, _: td3_act(actor, o), state, params, record)
    return ep.end.success, env.obs_position(ep.final_obs), ep


def make_pick(approach: Trainer, lift: Trainer):
    """A jittable `pick(key, actor_a, actor_l, hyper_a, hyper_l)` -> per-environment arrays."""
    env_a, env_l = approach.env, lift.env
    r = env_l.robot
    clearance = float(r.finger_open) - float(r.cube_half)

    def pick(key, actor_a, actor_l, hyper_a, hyper_l):
        k_a, k_l = jax.random.split(key)
        s_l = env_l.reset(k_l, hyper_l.env)
        s_a = env_a.reset(k_a, hyper_a.env)._replace(mass=s_l.mass)
        cube = s_a.goal
        _, tcp, ep_a = _greedy(env_a, s_a, actor_a, hyper_a.env)
        ok_a = ep_a.end.held  # settled at the grasp point, not passing through its radius
        lateral = jnp.linalg.norm((tcp - cube)[:, :2], axis=-1)
        grasped = ok_a & (lateral <= clearance)
        s_l = env_l.grasp_at(s_l, cube)
        ok_l, _, ep_l = _greedy(env_l, s_l, actor_l, hyper_l.env)
        # the cube's offset from the TCP at the lift's start and at its last step
        cube_q = r.cube_qpos[:3]
        start_off = jnp.linalg.norm(s_l.data.qpos[:, cube_q] - env_l.obs_position(s_l.obs), axis=-1)
        last = jnp.maximum(ep_l.live.sum(0) - 1, 0)
        pick_last = jax.vmap(lambda x, i: x[i], in_axes=(1, 0))
        end_off = jnp.linalg.norm(
            pick_last(ep_l.record.qpos[..., cube_q], last) - pick_last(ep_l.record.pos, last),
            axis=-1,
        )
        frames = {  # both stages one after the other, for the video: (T_a + T_l, B, ...)
            "qpos": jnp.concatenate([ep_a.record.qpos, ep_l.record.qpos]),
            "stiffness": jnp.concatenate([ep_a.record.stiffness, ep_l.record.stiffness]),
            "valid": jnp.concatenate([ep_a.live, ep_l.live & grasped[None]]),
            "goal_a": s_a.goal,
            "goal_l": s_l.goal,
        }
        return frames, {
            "mass": s_l.mass,
            "approach": ok_a,
            "grasp": grasped,
            "lift": ok_l,
            "full": grasped & ok_l,
            "lateral_m": lateral,
            "lift_held": ep_l.end.held,
            "dropped": ep_l.end.dropped,
            "diverged": ep_l.end.diverged,
            "slip_m": end_off - start_off,
        }

    return pick


def causes(o: dict) -> dict:
    """Each episode's one cause (CAUSES, first that applies), as boolean arrays."""
    left = np.ones_like(np.asarray(o["approach"], bool))
    out = {}
    for name, hit in (
        ("missed_approach", ~np.asarray(o["approach"], bool)),
        ("outside_clearance", ~np.asarray(o["grasp"], bool)),
        ("success", np.asarray(o["lift"], bool)),
        ("dropped", np.asarray(o["dropped"], bool)),
        ("diverged", np.asarray(o["diverged"], bool)),
        ("timeout", np.ones_like(left)),
    ):
        out[name] = left & hit
        left = left & ~hit
    return {name: out[name] for name in CAUSES}


EPISODE_COLUMNS = ("episode", "mass_kg", "cause", "lateral_offset_m", "slip_m", "lift_held")


def episode_rows(out: dict) -> list[dict]:
    """One row per episode (EPISODE_COLUMNS): its cube's mass, its one cause, the grasp
    point's lateral offset, the slip and whether the lift held, for `pick_episodes.csv`."""
    o = jax.device_get(out)
    cause = causes(o)
    names = np.full(np.asarray(o["mass"]).shape, "", dtype=object)
    for name, hit in cause.items():
        names[hit] = name
    return [
        {
            "episode": i,
            "mass_kg": round(float(o["mass"][i]), 4),
            "cause": names[i],
            "lateral_offset_m": round(float(o["lateral_m"][i]), 5),
            "slip_m": round(float(o["slip_m"][i]), 5),
            "lift_held": int(bool(o["lift_held"][i])),
        }
        for i in range(names.shape[0])
    ]


def summarise(out: dict) -> dict:
    o = jax.device_get(out)
    mass = o["mass"]
    bins = jax.device_get(mass_bins(mass))
    res: dict = {"episodes": int(mass.shape[0])}
    for k in ("full", "approach", "grasp", "lift"):
        res[f"{k}_success_rate"] = float(o[k].mean())
    res["lift_success_given_grasp"] = (
        float(o["lift"][o["grasp"]].mean()) if o["grasp"].any() else float("nan")
    )
    by = {}
    for b, name in enumerate(BIN_NAMES):
        sel = bins[..., b]
        by[name] = {
            "episodes": int(sel.sum()),
            "full": float(o["full"][sel].mean()) if sel.any() else float("nan"),
            "approach": float(o["approach"][sel].mean()) if sel.any() else float("nan"),
            "lift": float(o["lift"][sel].mean()) if sel.any() else float("nan"),
        }
    res["success_by_mass"] = by
    res["mean_lateral_offset_m"] = float(o["lateral_m"].mean())
    grasped = o["grasp"].astype(bool)
    cause = causes(o)
    res["causes"] = {k: float(v.mean()) for k, v in cause.items()}
    res["causes_by_mass"] = {
        name: {k: float(v[bins[..., b]].mean()) if bins[..., b].any() else float("nan")
               for k, v in cause.items()}
        for b, name in enumerate(BIN_NAMES)
    }  # fmt: skip
    slipped = grasped & (o["slip_m"] > SLIP_M) & ~o["dropped"].astype(bool)
    res["slip_rate_given_grasp"] = float(slipped[grasped].mean()) if grasped.any() else float("nan")
    res["lift_held_rate_given_grasp"] = (
        float(o["lift_held"][grasped].mean()) if grasped.any() else float("nan")
    )
    res["full_held_rate"] = float((grasped & o["lift_held"].astype(bool)).mean())
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vicjax.pick", description=__doc__.split("\n")[0])
    ap.add_argument("--approach", required=True, help="run folder of a trained approach policy")
    ap.add_argument("--lift", required=True, help="run folder of a trained lift policy")
    ap.add_argument("--episodes", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="JSON file (default LIFT_RUN/pick.json)")
    ap.add_argument("--video", action="store_true", help="render the first episodes as MP4/GIF")
    ap.add_argument("--video-episodes", type=int, default=3)
    args = ap.parse_args(argv)
    try:
        if args.episodes < 1:
            raise vcfg.ConfigError(f"--episodes must be >= 1, got {args.episodes}")
        approach = load_policy(Path(args.approach), args.episodes)
        lift = load_policy(Path(args.lift), args.episodes)
        for run, want in ((approach, "approach"), (lift, "lift")):
            if run.trainer.spec.env.phase != want:
                raise vcfg.ConfigError(
                    f"--{want}: the run's env.phase is {run.trainer.spec.env.phase!r}, not {want!r}"
                )
    except (vcfg.ConfigError, ckpt.CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    pick = jax.jit(make_pick(approach.trainer, lift.trainer))
    frames, out = pick(
        jax.random.PRNGKey(args.seed), approach.actor, lift.actor, approach.hyper, lift.hyper
    )
    res = summarise(out)
    res.update(
        approach_run=str(args.approach),
        lift_run=str(args.lift),
        approach_iteration=approach.iteration,
        lift_iteration=lift.iteration,
    )
    path = Path(args.out) if args.out else Path(args.lift) / "pick.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=2) + "\n")
    with open(path.with_name(path.stem + "_episodes.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=EPISODE_COLUMNS)
        w.writeheader()
        w.writerows(episode_rows(out))
    if args.video:
        f = jax.device_get(frames)
        n = min(args.video_episodes, args.episodes)
        dt = approach.trainer.spec.env.period  # frames of both stages shown at this pace
        try:
            video = render.render_episodes(
                lift.trainer.env.robot.mj_model,
                f["qpos"][:, :n],
                goals=f["goal_l"][:n],
                masses=jax.device_get(out["mass"])[:n],
                stiffness=f["stiffness"][:, :n],
                valid=f["valid"][:, :n],
                dt=dt,
                path_mp4=path.with_suffix(".mp4"),
                path_gif=path.with_suffix(".gif"),
            )
        except render.RenderUnavailable as err:
            print(f"error: --video: {err}", file=sys.stderr)
            return 2
        print(f"video: {video['frames']} frames, wrote {video['path']} and {video['gif']}")
    bins = ", ".join(f"{k} {v['full']:.2f}" for k, v in res["success_by_mass"].items())
    print(
        f"full pick success {res['full_success_rate']:.3f} ({bins}); approach "
        f"{res['approach_success_rate']:.3f}, grasp {res['grasp_success_rate']:.3f}, lift "
        f"{res['lift_success_rate']:.3f}; wrote {path}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
