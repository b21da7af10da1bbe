"""Judging a trained policy against baselines on the same episodes.

Owns `baselines` (random, the exploring policy and the best constant on a grid, chosen by the
task's own metrics, `tasks.judged_by`, with the learning gain's 95% CI) and `side_by_side` (one
policy under several settings, e.g. two physics engines, on the same episodes: paired
differences overall and per mass bin) with its table. The precision lift's comparison (the
per-mass oracle, searched baselines) is `vicjax.compare`.
"""

from __future__ import annotations

import itertools

import numpy as np

from vicjax import stats
from vicjax.env.tasks import task_class
from vicjax.programs import Programs
from vicjax.rollouts import episodes, policy
from vicjax.trainer import (
    BIN_NAMES,
    Hyper,
    Policy,
    mass_bins,
)


def baselines(progs: Programs, actor, hyper: Hyper, key, n: int, grid: int) -> dict:
    """The learned policy against the baselines on the same episodes: uniform random actions,
    the exploring policy (the actor with the training's noise) and the best constant action
    (a constant stiffness per axis) on a grid of `grid` values per axis over [-1, 1], best by
    the thesis's success rate (ties: held rate, then reward; the precision lift: by return
    alone). A sweep of the precision lift uses `vicjax.compare` instead (one set of episodes
    for all members, the per-mass oracle). "Learning gain" = learned - best constant per
    episode, mean with a 95% CI, for success, held and reward. For a sweep every value is a
    list over members."""
    members = key.shape[0] if progs.members else None
    learned = stats.outcomes(episodes(progs, actor, hyper, key, n)[1])
    rnd = stats.outcomes(episodes(progs, actor, hyper, key, n, policy(progs, 2, None, members))[1])
    # the behaviour policy the training collected with: a greedy policy that does worse than
    # it has a reason to find (issue 14's approach: greedy 0.33 against exploring 0.98)
    explore = episodes(progs, actor, hyper, key, n, policy(progs, Policy.EXPLORE, None, members))
    exploring = stats.outcomes(explore[1])
    values = np.linspace(-1.0, 1.0, grid)
    # the task's own metric first: the precision lift is judged by its return (which pays for
    # holding and for stiffness), the thesis's tasks by success, then held, then return
    order = task_class(progs.spec.env.phase, progs.spec.env.task).judged_by
    best, best_score, best_action = None, None, None
    for a in itertools.product(values, repeat=progs.spec.td3.act_dim):
        out = stats.outcomes(episodes(progs, actor, hyper, key, n, policy(progs, 1, a, members))[1])
        score = np.stack([out[k].mean(-1) for k in order])
        if best is None:
            best, best_score = out, score
            best_action = np.broadcast_to(np.asarray(a), score.shape[1:] + (len(a),)).copy()
            continue
        better = _lexi_greater(score, best_score)
        best = {k: np.where(better[..., None], out[k], best[k]) for k in out}
        best_score = np.where(better, score, best_score)
        best_action = np.where(better[..., None], np.asarray(a), best_action)

    def rates(o):
        return {k: o[k].mean(-1).tolist() for k in o}

    law = hyper.env.law
    lo, hi = np.asarray(law.k_low), np.asarray(law.k_high)
    k_best = lo[..., None] + 0.5 * (best_action + 1.0) * (hi - lo)[..., None]
    return {
        "episodes": int(learned["success"].shape[-1]),
        "learned": rates(learned),
        "random": rates(rnd),
        "best_constant": {
            **rates(best),
            "action": best_action.tolist(),
            "stiffness_n_per_m": k_best.tolist(),
            "grid_per_axis": grid,
        },
        "learning_gain": {k: stats.paired_gain(learned[k], best[k]) for k in learned},
        "exploring": rates(exploring),
        "greedy_minus_exploring": {k: stats.paired_gain(learned[k], exploring[k]) for k in learned},
    }


SIDE_BY_SIDE = ("success", "held", "final_distance_m", "dist_x", "dist_y", "dist_z", "reward")


def _episode_table(end) -> dict[str, np.ndarray]:
    """Per-episode values of SIDE_BY_SIDE and the mass (one evaluation, episodes on axis 0)."""
    dist = np.asarray(end.dist, np.float64)
    return {
        **stats.outcomes(end),
        "final_distance_m": np.linalg.norm(dist, axis=-1),
        "dist_x": dist[..., 0],
        "dist_y": dist[..., 1],
        "dist_z": dist[..., 2],
        "mass": np.asarray(end.mass, np.float64),
    }


def side_by_side(ends: dict) -> dict:
    """One policy's evaluations on the same episodes under several settings (e.g. two physics
    engines), `ends` = {name: each episode's end metrics} with the reference first: for each,
    success, held success, final distance and its per-axis errors and return, overall and per
    mass bin; for each other, its paired per-episode difference from the reference (mean and
    95% CI), overall and per mass bin. ValueError when the episodes' masses differ (they are not
    the same episodes)."""
    names = list(ends)
    rows = {n: _episode_table(e) for n, e in ends.items()}
    mass = rows[names[0]]["mass"]
    for n in names[1:]:
        if not np.array_equal(rows[n]["mass"], mass):
            raise ValueError(f"{n!r} was not evaluated on {names[0]!r}'s episodes (masses differ)")
    bins = np.asarray(mass_bins(mass))
    used = [(b, name) for b, name in enumerate(BIN_NAMES) if bins[:, b].any()]

    def means(r, sel):
        return {k: float(r[k][sel].mean()) for k in SIDE_BY_SIDE}

    def diffs(r, ref, sel):
        return {k: stats.paired_gain(r[k][sel], ref[k][sel]) for k in SIDE_BY_SIDE}

    every = np.ones(mass.shape, bool)
    out = {"episodes": int(mass.shape[0]), "reference": names[0], "settings": {}}
    for n in names:
        r = rows[n]
        entry = {**means(r, every), "by_mass": {b: means(r, bins[:, i]) for i, b in used}}
        if n != names[0]:
            ref = rows[names[0]]
            entry["minus_reference"] = {
                **diffs(r, ref, every),
                "by_mass": {b: diffs(r, ref, bins[:, i]) for i, b in used},
            }
        out["settings"][n] = entry
    return out


def side_by_side_table(result: dict) -> str:
    """`side_by_side`'s result as a Markdown table: a row per setting and mass bin."""
    head = "| setting | masses | success | held | final dist (mm) | x / y / z error (mm) |"
    lines = [head, "|---|---|---|---|---|---|"]
    for n, e in result["settings"].items():
        for label, v in [("all", e), *e["by_mass"].items()]:
            mm = [1e3 * v[k] for k in ("dist_x", "dist_y", "dist_z")]
            lines.append(
                f"| {n} | {label} | {v['success']:.3f} | {v['held']:.3f} | "
                f"{1e3 * v['final_distance_m']:.1f} | {mm[0]:.1f} / {mm[1]:.1f} / {mm[2]:.1f} |"
            )
    for n, e in result["settings"].items():
        d = e.get("minus_reference")
        if d is None:
            continue
        for label, v in [("all", d), *d["by_mass"].items()]:
            parts = []
            for k, scale, unit in (
                ("success", 1, ""),
                ("held", 1, ""),
                ("final_distance_m", 1e3, " mm"),
            ):
                lo, hi = (scale * x for x in (v[k]["ci95"][0], v[k]["ci95"][1]))
                parts.append(f"{k} {scale * v[k]['mean']:+.3f}{unit} [{lo:+.3f}, {hi:+.3f}]")
            lines.append(f"{n} - {result['reference']} ({label}): " + "; ".join(parts))
    return "\n".join(lines)


def _lexi_greater(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a > b lexicographically along the first axis (per member for the rest)."""
    greater = np.zeros(a.shape[1:], bool)
    decided = np.zeros(a.shape[1:], bool)
    for i in range(a.shape[0]):
        greater |= ~decided & (a[i] > b[i])
        decided |= a[i] != b[i]
    return greater
