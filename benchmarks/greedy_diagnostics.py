"""Why a greedy policy does worse than the policy that trained it: measurements on a run.

`python benchmarks/greedy_diagnostics.py RUN_DIR [--episodes N] [--states N] [--out F]`

From a run's last checkpoint (actor, twin critics and replay buffer; of a saved policy alone,
such as a sweep's member, only the first item, with the stiffness at the range's ends along
the episodes) it measures:
- the greedy and the exploring policy (the actor plus the training's Gaussian noise) on the
  same episodes: success, held and return, and their paired difference with its 95% CI;
- the greedy action's distribution per axis on states from the replay buffer: a histogram
  over [-1, 1] and the fraction within 0.01 of a bound (a saturated tanh, whose gradient
  vanishes: an actor stuck at K = k_low cannot learn its way back);
- how saturated the actor's tanh is: the median |u| of its inputs and the fraction of states
  where tanh'(u) < 0.01 (in float32 it is exactly 0 beyond |u| ~ 9: no gradient reaches the
  actor there, and Adam cannot scale up a zero);
- Q along one action axis at a time at those states (the other axes at the greedy action):
  where along each axis the critic's maximum lies against the actor's choice, and the
  Q it says is lost. An actor at a bound with the critic's maximum inside the range is an
  optimisation failure of the actor; a critic that also prefers the bound points at the
  value targets (time-outs, failure rewards).
Prints a table and writes the JSON (default RUN_DIR/greedy_diagnostics.json). Issue 14.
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
from vicjax import programs, rollouts, runner
from vicjax.nn import mlp_apply
from vicjax.td3 import q_value
from vicjax.trainer import Policy

LEVELS = 21


def action_profile(ts, states: int, key) -> dict:
    """Greedy actions and Q along each axis at `states` replay states."""
    data, size = ts.replay.data, int(ts.replay.size)
    idx = jax.random.choice(key, size, (min(states, size),), replace=False)
    obs = jnp.asarray(data.obs)[idx]
    u = mlp_apply(ts.td3.actor, obs)  # (S, A) the tanh's inputs
    greedy = jnp.tanh(u)
    grid = jnp.linspace(-1.0, 1.0, LEVELS)

    def along(axis):
        acts = (
            jnp.broadcast_to(greedy[None], (LEVELS, *greedy.shape))
            .at[:, :, axis]
            .set(grid[:, None])
        )
        return jax.vmap(lambda a: q_value(ts.td3.critic1, obs, a))(acts)  # (LEVELS, S)

    q = jax.jit(jax.vmap(along))(jnp.arange(greedy.shape[1]))  # (A, LEVELS, S)
    q_greedy = q_value(ts.td3.critic1, obs, greedy)
    g, q, q_greedy, u = (np.asarray(x) for x in (greedy, q, q_greedy, u))
    slope = 1.0 - g.astype(np.float32) ** 2  # tanh'(u) as float32 gradients see it
    best = np.asarray(grid)[q.argmax(1)]  # (A, S) the critic's best value per axis
    out = {"states": int(obs.shape[0]), "axes": []}
    for a in range(g.shape[1]):
        hist, _ = np.histogram(g[:, a], bins=10, range=(-1.0, 1.0))
        out["axes"].append(
            {
                "greedy_hist": (hist / hist.sum()).tolist(),
                "at_low_bound": float((g[:, a] < -0.99).mean()),
                "at_high_bound": float((g[:, a] > 0.99).mean()),
                "greedy_mean": float(g[:, a].mean()),
                "preact_abs_median": float(np.median(np.abs(u[:, a]))),
                "tanh_slope_below_0.01": float((slope[:, a] < 0.01).mean()),
                "critic_best_mean": float(best[a].mean()),
                "critic_prefers_other": float((np.abs(best[a] - g[:, a]) > 0.2).mean()),
                "q_lost_mean": float((q[a].max(0) - q_greedy).mean()),
                "q_profile_mean": q[a].mean(1).tolist(),
            }
        )
    return out


def policy_outcomes(progs, actor, hyper, key, n: int, k_range=None) -> dict:
    """The greedy and the exploring policy on the same episodes, and their paired
    difference in success (mean, 95% CI half-width). With `k_range` (low, high N/m), also the
    fraction of each policy's steps whose stiffness sits at either end, per axis (what a
    policy without its replay buffer shows of a saturated actor)."""
    ends, at_bounds = {}, {}
    for name, kind in (("greedy", Policy.LEARNED), ("exploring", Policy.EXPLORE)):
        evs = rollouts.rounds(progs, actor, hyper, key, n, rollouts.policy(progs, kind))
        ends[name] = jax.tree.map(lambda *xs: np.concatenate(xs), *[ev.end for ev in evs])
        if k_range is not None:
            live = np.concatenate([np.asarray(ev.live) for ev in evs], axis=1)  # (T, B)
            k = np.concatenate([np.asarray(ev.frames.stiffness) for ev in evs], axis=1)
            tol = 1e-3 * (k_range[1] - k_range[0])
            at_bounds[name] = {
                f"at_{end}": ((np.abs(k - v) < tol)[live]).mean(0).tolist()
                for end, v in (("low", k_range[0]), ("high", k_range[1]))
            }
    res: dict = {"policies": {}}
    for name, end in ends.items():
        res["policies"][name] = {
            "success": float(np.mean(end.success)),
            "held": float(np.mean(end.held)),
            "reward": float(np.mean(end.episode_return)),
            "final_distance_axes_m": np.asarray(end.dist).mean(0).tolist(),
            **({"stiffness_at_bounds": at_bounds[name]} if name in at_bounds else {}),
        }
    d = np.asarray(ends["greedy"].success, float) - np.asarray(ends["exploring"].success, float)
    half = 1.96 * d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else float("nan")
    res["greedy_minus_exploring_success"] = {"mean": float(d.mean()), "ci95_half": float(half)}
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--episodes", type=int, default=None, help="default: train.eval_episodes")
    ap.add_argument("--states", type=int, default=1024)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    try:
        run = runner.restore(args.run_dir, whole=True)
    except ckpt.CheckpointError:  # a saved policy alone (a sweep's member): no replay, no critic
        run = runner.restore(args.run_dir)
    cfg, ts = run.config, run.state
    progs = programs.for_run(cfg.spec(), cfg.train.devices)
    _, k_eval = runner.run_keys(cfg.train.seed)
    n = args.episodes or cfg.train.eval_episodes
    res = {"run": str(args.run_dir), "iteration": int(run.meta["iteration"])}
    # the frames' stiffness is in N/m, as env.k_range is under the thesis text's law (the
    # code's law gives its range per cm)
    k_range = cfg.env.k_range if cfg.env.law != "thesis_code" else None
    res.update(policy_outcomes(progs, run.actor, cfg.hyper(), k_eval, n, k_range))
    if ts is not None:
        res["actions"] = action_profile(ts, args.states, jax.random.PRNGKey(1))

    for name, p in res["policies"].items():
        print(
            f"{name:>9}: success {p['success']:.3f}, held {p['held']:.3f}, return "
            f"{p['reward']:.1f}, final |dx|,|dy|,|dz| "
            + ", ".join(f"{x:.3f}" for x in p["final_distance_axes_m"])
        )
        b = p.get("stiffness_at_bounds")
        if b is None:
            continue
        print(
            f"{'':>9}  steps at K low (x,y,z) "
            + ", ".join(f"{x:.2f}" for x in b["at_low"])
            + ", at K high "
            + ", ".join(f"{x:.2f}" for x in b["at_high"])
        )
    g = res["greedy_minus_exploring_success"]
    print(f"greedy - exploring success: {g['mean']:+.3f} +- {g['ci95_half']:.3f}")
    if "actions" not in res:
        out = Path(args.out) if args.out else Path(args.run_dir) / "greedy_diagnostics.json"
        out.write_text(json.dumps(res, indent=1) + "\n")
        return 0
    print(
        "axis | at -1 | at +1 | greedy mean | median |u| | tanh' < 0.01 | critic's best | "
        "critic prefers other | Q lost"
    )
    for a, ax in enumerate(res["actions"]["axes"]):
        print(
            f"{'xyz'[a]:>4} | {ax['at_low_bound']:.2f} | {ax['at_high_bound']:.2f} | "
            f"{ax['greedy_mean']:+.2f} | {ax['preact_abs_median']:.1f} | "
            f"{ax['tanh_slope_below_0.01']:.2f} | {ax['critic_best_mean']:+.2f} | "
            f"{ax['critic_prefers_other']:.2f} | {ax['q_lost_mean']:.3f}"
        )
    out = Path(args.out) if args.out else Path(args.run_dir) / "greedy_diagnostics.json"
    out.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
