"""Constant stiffness against cube mass: which constant K is best for which mass.

`python benchmarks/constant_k_grid.py --config experiments/precision_lift/torque_vic.toml
    [--set section.key=value ...] [--masses 1 2 3 4] [--levels 9] [--episodes 8] [--out F]`

For every mass (exactly that mass, no range) and every constant action on a grid
(`--levels` values over [`--action-low`, 1], the same on the three translational axes: an
isotropic K; `--z-only` keeps x and y at `--xy-action` and grids z alone), runs `--episodes`
episodes of the config's task on the same starts (one key for every mass and action) and
prints, per mass, the mean return, the held rate and the final z error. The table ends with
the best K per mass, the best single K over all masses (by mean return over the masses, each
weighted equally) and what that single K loses against the best per mass: the measurement
that decides whether a task can reward a varying stiffness at all (issue 13). Writes the
full grid as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import config as vcfg
from vicjax import trainer
from vicjax.env import UR5Env


def grid_actions(levels: int, z_only: bool, xy_action: float, low: float = -1.0) -> np.ndarray:
    values = np.linspace(low, 1.0, levels)
    if z_only:
        return np.stack(
            [np.full_like(values, xy_action), np.full_like(values, xy_action), values], 1
        )
    return np.repeat(values[:, None], 3, axis=1)


def measure(cfg: vcfg.Config, masses, actions: np.ndarray, episodes: int, seed: int = 0) -> dict:
    n = len(actions) * episodes
    cfg = vcfg.with_values(cfg, {"env.num_envs": n, "env.mass_range": [1.0, 1.0]})
    env = UR5Env.create(cfg.spec().env)
    params = cfg.hyper().env
    act = jnp.asarray(np.repeat(actions, episodes, axis=0), jnp.float32)
    # every action's episodes start from the same states (episode e of each action alike)
    key = jax.random.PRNGKey(seed)

    def one_mass(mass):
        p = params._replace(mass_low=mass, mass_high=mass)
        starts = jax.random.split(key, episodes)
        state = jax.vmap(env.reset_env, in_axes=(0, None))(jnp.tile(starts, (len(actions), 1)), p)
        ep = trainer.first_episodes(env, lambda obs, k: act, state, p)
        return ep.end

    run = jax.jit(jax.vmap(one_mass))
    t0 = time.perf_counter()
    end = jax.block_until_ready(run(jnp.asarray(masses, jnp.float32)))
    wall = time.perf_counter() - t0
    k = jax.vmap(lambda a: env.interface.stiffness(params.controller, a, params))(act[::episodes])

    def per_cell(x):
        x = np.asarray(x, np.float64)
        return x.reshape(len(masses), len(actions), episodes, *x.shape[2:]).mean(2)

    return {
        "masses_kg": list(map(float, masses)),
        "actions": actions.tolist(),
        "stiffness_n_per_m": np.asarray(k).tolist(),
        "episodes": episodes,
        "return": per_cell(end.episode_return).tolist(),
        "held": per_cell(end.held).tolist(),
        "success": per_cell(end.success).tolist(),
        "final_distance_m": per_cell(jnp.linalg.norm(end.dist, axis=-1)).tolist(),
        "final_dz_m": per_cell(end.dist[..., 2]).tolist(),
        "dropped": per_cell(end.dropped).tolist(),
        # N, the task's contact force at its largest in the episode (the place task: the
        # table's push beyond the cube's weight; 0 for a task that measures none)
        "peak_force_n": per_cell(end.peak_force).tolist(),
        "wall_s_with_compile": wall,
    }


def best(res: dict) -> dict:
    """Best constant per mass, the best single constant for all masses, and its loss."""
    ret = np.asarray(res["return"])  # (masses, actions)
    per_mass = ret.argmax(1)
    single = ret.mean(0).argmax()
    k = np.asarray(res["stiffness_n_per_m"])
    loss = ret.max(1) - ret[:, single]
    return {
        "best_per_mass": [
            {"mass_kg": m, "stiffness_n_per_m": k[i].tolist(), "return": float(ret[j, i])}
            for j, (m, i) in enumerate(zip(res["masses_kg"], per_mass, strict=True))
        ],
        "best_single": {"stiffness_n_per_m": k[single].tolist(), "return": ret[:, single].tolist()},
        "single_loss_per_mass": loss.tolist(),
        "single_loss_mean": float(loss.mean()),
    }


def table(res: dict, summary: dict) -> str:
    k = np.asarray(res["stiffness_n_per_m"])
    rows = [
        f"{'K (N/m)':>22} | "
        + " | ".join(f"{m:>4.1f} kg ret / held / dz / peak F" for m in res["masses_kg"])
    ]
    for i in range(len(k)):
        cells = [
            f"{res['return'][j][i]:8.1f} / {res['held'][j][i]:4.2f} / "
            f"{100 * res['final_dz_m'][j][i]:4.1f}cm / {res['peak_force_n'][j][i]:5.1f}N"
            for j in range(len(res["masses_kg"]))
        ]
        rows.append(
            f"{np.array2string(k[i], precision=0, separator=','):>22} | " + " | ".join(cells)
        )
    for b in summary["best_per_mass"]:
        rows.append(
            f"best for {b['mass_kg']:.1f} kg: K = {np.round(b['stiffness_n_per_m'])}, "
            f"return {b['return']:.1f}"
        )
    rows.append(
        f"best single K = {np.round(summary['best_single']['stiffness_n_per_m'])}: loses "
        + ", ".join(f"{x:.1f}" for x in summary["single_loss_per_mass"])
        + f" of return per mass (mean {summary['single_loss_mean']:.1f})"
    )
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--masses", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0])
    ap.add_argument("--levels", type=int, default=9)
    ap.add_argument("--z-only", action="store_true")
    ap.add_argument("--xy-action", type=float, default=0.0)
    ap.add_argument("--action-low", type=float, default=-1.0, help="the grid spans [this, 1]")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--out", default="constant_k_grid.json")
    args = ap.parse_args(argv)
    try:
        cfg = vcfg.load(args.config, args.set)
    except vcfg.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    actions = grid_actions(args.levels, args.z_only, args.xy_action, args.action_low)
    res = measure(cfg, args.masses, actions, args.episodes)
    summary = best(res)
    print(table(res, summary))
    print(f"({res['wall_s_with_compile']:.0f} s with compile, {jax.devices()[0].device_kind})")
    Path(args.out).write_text(
        json.dumps({"config": vcfg.to_toml(cfg), "device": jax.devices()[0].device_kind,
                    **res, **summary}, indent=1) + "\n"
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
