"""Derivative-free search for the strongest baselines a learned stiffness is judged against.

Owns the search (issue 32): a compass (pattern) search over a box, for the best constant
stiffness (K_x, K_y, K_z untied) and the best open-loop schedule (one stiffness per axis per
segment of the episode). It knows nothing of MuJoCo or of episodes: `evaluate(points)` takes a
(P, D) batch of candidate points and returns their (P,) scores (higher is better), so the
caller can spread a batch over a program's member slots and pay one round of episodes for
several candidates (`vicjax.compare` does). Every point it returns was scored by `evaluate`;
it moves only to a strictly better point, so its result is never worse than its start.

The search: from `x0` with step `step` (per dimension), score the 2 D neighbours x +- step e_i
(clipped to the box); move to the best if it beats the current point, otherwise halve the
step; stop when every step is below `min_step` (the search has converged) or `max_evals`
points were scored, or after `max_batches` batches (a budget: the result is then a lower bound
on what the search would reach, says so in `converged`, and carries the state to go on from).

`pattern=True` adds one point to every batch after the first: the last batch's pattern move,
x plus every coordinate's better neighbour that beat x (when two or more did), which the
plain search would reach one coordinate a batch. In 30 dimensions (a 10-segment schedule),
where the objective is nearly a sum over the segments, that move is most of the progress; the
stopping rule and the guarantee are the plain search's (it ends where no neighbour at the
last step beats it, and every point it returns was scored).

A search can be stopped and resumed: `on_batch(state)` receives its whole state
(`CompassState`, plain lists: JSON as it is) after every batch, and `compass(..., resume=state)`
goes on from it exactly as the uninterrupted search would have (a schedule search of 30
dimensions outlasts one sitting of a 2-core CPU).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class CompassState:
    """Everything a compass search carries from one batch to the next, as plain lists."""

    x: list  # the current (best) point
    value: float
    step: list
    start_value: float
    evals: int
    batches: int
    path: list  # [[x, value], ...]
    seen: list  # every point scored (never scored twice)
    pattern: bool = False  # the search's kind (a resume must be of the same kind)
    pending: list | None = None  # the pattern move the next batch scores (pattern=True)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class SearchResult:
    x: np.ndarray  # (D,) the best point scored
    value: float  # its score
    start_value: float  # the score of x0
    evals: int  # points scored (x0 included)
    batches: int  # calls of evaluate
    path: tuple  # ((x, value), ...) every accepted point, x0 first
    converged: bool = True  # every step below min_step (False: stopped by a budget)
    state: CompassState | None = None  # the state to resume from (as on_batch hands it)


def compass(
    evaluate: Callable[[np.ndarray], np.ndarray],
    x0,
    step,
    min_step,
    lo,
    hi,
    max_evals: int = 10_000,
    on_batch: Callable[[CompassState], None] | None = None,
    resume: CompassState | dict | None = None,
    pattern: bool = False,
    max_batches: int | None = None,
) -> SearchResult:
    """Compass search of `evaluate` over the box [lo, hi] (see the module docstring), with
    the pattern move if `pattern`; `on_batch` and `resume` make it resumable, and a search
    stopped by `max_batches` (counted from the start, whole batches) goes on exactly from its
    result's `state`."""
    x = np.asarray(x0, np.float64).copy()
    d = x.size
    step = np.broadcast_to(np.asarray(step, np.float64), (d,)).copy()
    min_step = np.broadcast_to(np.asarray(min_step, np.float64), (d,))
    lo = np.broadcast_to(np.asarray(lo, np.float64), (d,))
    hi = np.broadcast_to(np.asarray(hi, np.float64), (d,))
    if np.any(step <= 0) or np.any(min_step <= 0):
        raise ValueError("compass: step and min_step must be positive")
    if np.any(x < lo) or np.any(x > hi):
        raise ValueError(f"compass: x0 {x.tolist()} is outside the box [{lo}, {hi}]")

    def score(points: np.ndarray) -> np.ndarray:
        v = np.asarray(evaluate(points), np.float64)
        if v.shape != (len(points),):
            raise ValueError(f"evaluate returned shape {v.shape} for {len(points)} points")
        return v

    def state() -> CompassState:
        path_ = [[p.tolist(), v] for p, v in path]
        return CompassState(x.tolist(), value, step.tolist(), start, evals, batches, path_,
                            [[float(c) for c in p] for p in seen], pattern,
                            None if pending is None else pending.tolist())  # fmt: skip

    if resume is None:
        value = float(score(x[None])[0])
        start, evals, batches = value, 1, 1
        path = [(x.copy(), value)]
        seen = {tuple(x)}
        pending = None
    else:
        r = resume if isinstance(resume, CompassState) else CompassState(**resume)
        if not np.array_equal(np.asarray(r.path[0][0], np.float64), x):
            raise ValueError("compass: resume is another search's state (another x0)")
        if bool(r.pattern) != pattern:
            raise ValueError(f"compass: resume is a search with pattern={r.pattern}")
        pending = None if r.pending is None else np.asarray(r.pending, np.float64)
        x, value, step = np.asarray(r.x, np.float64), float(r.value), np.asarray(r.step)
        start, evals, batches = float(r.start_value), int(r.evals), int(r.batches)
        path = [(np.asarray(p, np.float64), float(v)) for p, v in r.path]
        seen = {tuple(float(c) for c in p) for p in r.seen}
    if max_batches is not None and max_batches < 1:
        raise ValueError(f"compass: max_batches must be >= 1, got {max_batches}")
    while (np.any(step >= min_step) and evals < max_evals
           and (max_batches is None or batches < max_batches)):  # fmt: skip
        cand = []
        for i in range(d):
            if step[i] < min_step[i]:
                continue
            for s in (1.0, -1.0):
                y = x.copy()
                y[i] = np.clip(y[i] + s * step[i], lo[i], hi[i])
                if tuple(y) not in seen:
                    cand.append(y)
        polls = len(cand)
        if pending is not None and tuple(pending) not in seen:
            cand.append(pending)
        cand = cand[: max_evals - evals]
        if not cand:
            step = step / 2.0
            continue
        pts = np.stack(cand)
        v = score(pts)
        evals, batches = evals + len(pts), batches + 1
        seen.update(tuple(p) for p in pts)
        pending = _pattern_move(x, value, pts[:polls], v[:polls], lo, hi) if pattern else None
        j = int(np.argmax(v))
        if v[j] > value:
            x, value = pts[j].copy(), float(v[j])
            path.append((x.copy(), value))
        else:
            step = step / 2.0
        if on_batch is not None:
            on_batch(state())
    return SearchResult(x, value, start, evals, batches, tuple(path),
                        bool(np.all(step < min_step)), state())  # fmt: skip


def _pattern_move(x, value, polls, scores, lo, hi) -> np.ndarray | None:
    """x plus, in every coordinate, the move of its better neighbour among `polls` if that
    beat `value` (x's score): None unless two or more coordinates did (one is the plain
    search's own move)."""
    move = np.zeros_like(x)
    best = np.full(x.shape, value)
    for p, s in zip(polls, scores, strict=True):
        (i,) = np.flatnonzero(p != x)  # a neighbour differs from x in one coordinate
        if s > best[i]:
            best[i], move[i] = s, p[i] - x[i]
    if np.count_nonzero(move) < 2:
        return None
    return np.clip(x + move, lo, hi)
