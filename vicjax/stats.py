"""Paired statistics of evaluation episodes, kept once for every comparison in vicjax.

Owns the per-episode outcomes of an evaluation (return, held and the thesis's success, read
from the episodes' end metrics) and the paired difference of two policies judged on the same
episodes (the same masses, starts and goals): its mean and 95% confidence interval by the
normal approximation of a paired mean, over every episode or a mask of them. Used by
`vicjax.runner` (the baselines, the side-by-side of two engines), `vicjax.compare` and
`vicjax.verdict`. Knows nothing about MuJoCo or the trainer.
"""

from __future__ import annotations

import math

import numpy as np

OUTCOMES = ("reward", "held", "success")


def outcomes(end) -> dict[str, np.ndarray]:
    """Per-episode return, held and success (float64) of an evaluation's end metrics
    (anything with episode_return, held and success: episodes on the last axis)."""
    return {
        "reward": np.asarray(end.episode_return, np.float64),
        "held": np.asarray(end.held, np.float64),
        "success": np.asarray(end.success, np.float64),
    }


def paired_gain(a, b, mask=None) -> dict:
    """Mean of a - b over the paired episodes (the last axis; where `mask`, a boolean over
    it), with its 95% CI and the number of episodes. One row of episodes gives floats; a
    batch of rows (e.g. a sweep's members along the first axis) gives a list per entry."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if mask is not None:
        d = d[..., np.asarray(mask, bool)]
    n = d.shape[-1]
    if n:
        mean = d.mean(-1)
    else:
        mean = np.full(d.shape[:-1], np.nan)
    if n > 1:
        half = 1.96 * d.std(-1, ddof=1) / math.sqrt(n)
    else:
        half = np.full(d.shape[:-1], np.nan)
    lo, hi = mean - half, mean + half
    return {
        "mean": np.asarray(mean).tolist(),
        "ci95": [np.asarray(lo).tolist(), np.asarray(hi).tolist()],
        "episodes": int(n),
    }
