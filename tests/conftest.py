"""Shared fixtures and the test session's compilation bookkeeping.

- XLA's CPU backend at LLVM -O1 with its older loop emitters (see below): the suite's
  programs compile in less time.
- One persistent XLA compilation cache for the session and the subprocesses some tests start
  (a program compiled once is loaded, not compiled again). It lives outside the clone, in the
  user's cache folder, so repeated local runs are warm; CI points VICJAX_JAX_CACHE at an
  empty folder, so its figure is the cold one.
- A per-test report of XLA compilation time (cache hits included, at their load time), so a
  test that adds a new program shows up in review: `pytest` prints the tests that compiled
  the most at the end (with pytest-xdist too).
- The smoke training run, made once per test process and shared by the train, evaluate,
  pick and sweep tests (in process: they share its compiled programs).
"""

import os
import time
from pathlib import Path

_cache = os.environ.get("VICJAX_JAX_CACHE") or str(
    Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "vicjax" / "jax"
)
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _cache)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
# LLVM at -O1 instead of XLA's -O2 for every program the suite compiles (and the subprocesses
# it starts inherit): about half of a cold run is XLA:CPU compilation, and -O1 compiles the
# MJX programs in about 60% of the time with their steps no slower at these batch sizes
# (measured on the 2-core CPU, 2026-12-18: a cold suite 522 s -> 357 s). The level changes
# float32 results in their last bits (the smoke sweep's returns by up to 1e-5 relative between
# -O0 and -O1, measured 2026-12-22), so a test compares only programs compiled at one level.
# -O0 is not used: its float32 tanh does not saturate (tanh(-12) = -0.9999998, not -1, with
# a gradient of 3.6e-7 instead of 0), which the TD3 saturation test needs as -O1 and -O2 have
# it. Setting the option yourself in XLA_FLAGS keeps yours.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    _flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = f"{_flags} --xla_backend_optimization_level=1".strip()

# XLA:CPU's older loop emitters instead of its MLIR fusion emitters: they compile the same
# programs in about half the time (a cold suite 592 s -> see BENCHMARKS.md, 2-core AMD EPYC,
# 2026-12-22; the MJX agreement program 29 s -> 20 s), with the same results at -O1 (tanh
# saturates; every test passes). XLA stops the process on a flag it does not know, so the
# flag is tried once in a child process first (the xdist workers inherit the answer).
_FUSION = "--xla_cpu_use_fusion_emitters=false"
if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", "") and not os.environ.get(
    "VICJAX_TRIED_FUSION_FLAG"
):
    import subprocess
    import sys

    _try = f"{os.environ['XLA_FLAGS']} {_FUSION}"
    _probe = subprocess.run(
        [sys.executable, "-c", "import jax; jax.jit(lambda x: x + 1)(1.0).block_until_ready()"],
        env={**os.environ, "XLA_FLAGS": _try, "JAX_PLATFORMS": "cpu"},
        capture_output=True,
    )
    os.environ["VICJAX_TRIED_FUSION_FLAG"] = "1"
    if _probe.returncode == 0:
        os.environ["XLA_FLAGS"] = _try

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.toml"

_COMPILE = {"s": 0.0, "n": 0, "hits": 0}


def _on_duration(event, duration, **_):
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILE["s"] += duration
        _COMPILE["n"] += 1


def _on_event(event, **_):
    if event == "/jax/compilation_cache/cache_hits":
        _COMPILE["hits"] += 1


jax.monitoring.register_event_duration_secs_listener(_on_duration)
jax.monitoring.register_event_listener(_on_event)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    item._vicjax_compile = dict(_COMPILE)
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    if call.when == "teardown" and hasattr(item, "_vicjax_compile"):
        b = item._vicjax_compile
        delta = (_COMPILE["s"] - b["s"], _COMPILE["n"] - b["n"], _COMPILE["hits"] - b["hits"])
        outcome.get_result().user_properties.append(("compile", delta))


_REPORT: dict = {}


def pytest_runtest_logreport(report):
    if report.when == "teardown":
        for name, value in report.user_properties:
            if name == "compile":
                _REPORT[report.nodeid] = value


def pytest_terminal_summary(terminalreporter):
    if not _REPORT:
        return
    rows = sorted(_REPORT.items(), key=lambda kv: -kv[1][0])
    total = sum(v[0] for v in _REPORT.values())
    tr = terminalreporter
    tr.section("XLA compilation per test (s, programs compiled or loaded, cache hits)")
    for nodeid, (s, n, hits) in rows[:20]:
        if s >= 1.0:
            tr.write_line(f"{s:8.1f} s {n:5d} {hits:5d}  {nodeid}")
    tr.write_line(f"{total:8.1f} s in all ({time.strftime('%H:%M:%S')})")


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


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """`python -m vicjax.train --config experiments/smoke.toml`, run in this process once:
    (run folder, what it printed)."""
    import contextlib
    import io

    from vicjax import train

    out = tmp_path_factory.mktemp("smoke") / "run"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = train.main(["--config", str(SMOKE), "--out", str(out)])
    assert code == 0, buf.getvalue()
    return out, buf.getvalue()


def render_unavailable() -> str | None:
    """Why no headless OpenGL backend renders here (None when one does); under
    VICJAX_REQUIRE_RENDER=1 (CI, which installs one) its absence fails the test instead."""
    from vicjax import render

    try:
        render.choose_backend()
    except render.RenderUnavailable as err:
        if os.environ.get("VICJAX_REQUIRE_RENDER") == "1":
            pytest.fail(f"VICJAX_REQUIRE_RENDER=1 but no OpenGL backend renders: {err}")
        return str(err)
    return None


def require_render():
    """Skips the calling test where no headless OpenGL backend can exist."""
    why = render_unavailable()
    if why:
        pytest.skip(f"no headless OpenGL backend on this machine: {why}")
