"""`python -m vicjax.evaluate RUN_DIR [--episodes N] [--checkpoint PATH] [--out DIR]`

Re-evaluates any checkpoint of a run with the deterministic policy: writes the same
`eval.json` as training does (success rate, success by mass bin, final distance), a PNG of five
episodes' TCP trajectories against their goals (the thesis's Figure 5.9), and a PNG of the
per-axis distance to the goal over each episode. Exits 2 with one line on a bad run folder or
checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax.td3 import td3_act
from vicjax.train import Programs
from vicjax.trainer import make_trainer


def rollout(trainer, ts, hyper, key):
    """One episode from fresh resets with the greedy policy: TCP positions (T+1, B, 3), goals
    (B, 3), per-axis distances (T, B, 3), done flags (T, B) and masses (B,)."""
    env = trainer.env
    s0 = env.reset(key, hyper.env)

    def body(s, _):
        nxt = env.step(s, td3_act(ts.td3.actor, s.obs), hyper.env)
        return nxt, (env.obs_position(nxt.final_obs), nxt.metrics.dist, nxt.metrics.done)

    _, (pos, dist, done) = jax.lax.scan(body, s0, None, length=env.cfg.episode_steps)
    pos = jnp.concatenate([env.obs_position(s0.obs)[None], pos], axis=0)
    return pos, s0.goal, dist, done, s0.mass


def _first_episode_mask(done):
    """(T, B) True up to and including each environment's first episode end."""
    ended_before = np.cumsum(done, axis=0) - done > 0
    return ~ended_before


def plot(pos, goal, dist, done, mass, out: Path, dt: float, n: int = 5) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos, goal, dist, done, mass = (np.asarray(x) for x in (pos, goal, dist, done, mass))
    keep = _first_episode_mask(done)
    n = min(n, pos.shape[1])
    t = np.arange(pos.shape[0]) * dt
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    for i in range(n):
        steps = int(keep[:, i].sum())
        for a, ax in enumerate(axes):
            line = ax.plot(t[: steps + 1], pos[: steps + 1, i, a], label=f"{mass[i]:.2f} kg")[0]
            ax.axhline(goal[i, a], color=line.get_color(), ls=":", lw=1)
    for a, ax in enumerate(axes):
        ax.set_title(f"TCP {'xyz'[a]} (dotted: goal)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Trajectories of the trained policy, five episodes")
    fig.tight_layout()
    traj = out / "trajectories.png"
    fig.savefig(traj, dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    steps = np.arange(1, dist.shape[0] + 1)
    masked = np.where(keep[..., None], dist, np.nan)
    for a, ax in enumerate(axes):
        for i in range(n):
            ax.plot(steps, masked[:, i, a], lw=1, alpha=0.8)
        mean = np.nanmean(masked[:, :, a], axis=1)
        ax.plot(steps, mean, color="k", lw=2, label="mean over episodes")
        ax.set_title(f"|x_d - p| along {'xyz'[a]}")
        ax.set_xlabel("step")
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    dpath = out / "distance_per_axis.png"
    fig.savefig(dpath, dpi=120)
    plt.close(fig)
    return [traj, dpath]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m vicjax.evaluate", description=__doc__.split("\n")[0]
    )
    ap.add_argument("run_dir")
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--checkpoint", default=None, help="default: RUN_DIR/checkpoints/last.npz")
    ap.add_argument("--out", default=None, help="where eval.json and the PNGs go (default RUN_DIR)")
    args = ap.parse_args(argv)
    run = Path(args.run_dir)
    try:
        cfg = vcfg.load(run / "config.toml")
        if args.episodes is not None and args.episodes < 1:
            raise vcfg.ConfigError(f"--episodes must be >= 1, got {args.episodes}")
        path = Path(args.checkpoint) if args.checkpoint else run / "checkpoints" / "last.npz"
        trainer = make_trainer(cfg)
        progs = Programs(trainer)
        hyper = trainer.hyper()
        k_init, k_eval = jax.random.split(jax.random.PRNGKey(cfg.train.seed))
        template = jax.eval_shape(progs.init, k_init, hyper)
        ts, meta = ckpt.load(path, template)
    except (vcfg.ConfigError, ckpt.CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    ts = jax.tree.map(jnp.asarray, ts)
    out = Path(args.out) if args.out else run
    out.mkdir(parents=True, exist_ok=True)
    result = progs.evaluate(ts, hyper, k_eval, args.episodes or cfg.train.eval_episodes)
    result.update(
        checkpoint=str(path),
        iteration=int(meta["iteration"]),
        env_steps=int(meta["iteration"]) * trainer.num_envs,
    )
    (out / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    traj = jax.jit(rollout, static_argnums=0)(trainer, ts, hyper, jax.random.fold_in(k_eval, 1))
    pngs = plot(*traj, out=out, dt=cfg.env_config().period)
    print(
        f"success {result['success_rate']:.3f} over {result['episodes']} episodes; "
        f"wrote {out / 'eval.json'}, {', '.join(p.name for p in pngs)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
