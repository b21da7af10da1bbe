"""Shared fixtures: scenes are loaded once per session (the MJX compile is the cost, not this)."""

import os
import tempfile

# One persistent XLA cache for the whole session, inherited by the subprocesses some tests
# start: a program compiled once (an env step, a training chunk) is not compiled again.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="vicjax-xla-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

# The SPEC section 1 table, written out again here as an independent reference.
SPEC_A = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
SPEC_D = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
SPEC_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
SPEC_MASS = np.array([3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
SPEC_COM = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.11993, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)
Q_HOME = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2])


def dh_frames(q):
    """NumPy standard-DH frames T_0..T_6 in base_link (= UR DH base rotated by pi about z)."""
    t = np.diag([-1.0, -1.0, 1.0, 1.0])
    frames = [t]
    for i in range(6):
        ct, st = np.cos(q[i]), np.sin(q[i])
        ca, sa = np.cos(SPEC_ALPHA[i]), np.sin(SPEC_ALPHA[i])
        a = np.array(
            [
                [ct, -st * ca, st * sa, SPEC_A[i] * ct],
                [st, ct * ca, -ct * sa, SPEC_A[i] * st],
                [0.0, sa, ca, SPEC_D[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        t = t @ a
        frames.append(t)
    return frames


def random_q(rng, n):
    """Joint angles spread over the arm's range, kept away from the wrist singularity."""
    qs = []
    while len(qs) < n:
        q = rng.uniform(-np.pi, np.pi, size=6)
        if abs(np.sin(q[4])) > 0.2 and abs(np.sin(q[2])) > 0.2:
            qs.append(q)
    return np.array(qs)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
