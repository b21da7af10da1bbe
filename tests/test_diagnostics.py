"""benchmarks/greedy_diagnostics.py on the smoke run: the measurements issue 14 asks for to
find why a greedy policy does worse than the exploring one."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group("smoke")  # the smoke run's evaluation program


def _module():
    spec = importlib.util.spec_from_file_location(
        "greedy_diagnostics", ROOT / "benchmarks" / "greedy_diagnostics.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_greedy_diagnostics_on_a_run(smoke_run, tmp_path):
    """Greedy and exploring policies on the same episodes, action saturation per axis and Q
    along each axis. Catches the exploring evaluation being the greedy one (no noise: equal
    returns), histograms that do not sum to one, and Q profiles of the wrong shape or NaN."""
    run, _ = smoke_run
    out = tmp_path / "diag.json"
    assert _module().main([str(run), "--episodes", "8", "--states", "64", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    g, e = res["policies"]["greedy"], res["policies"]["exploring"]
    assert g["reward"] != e["reward"]  # the exploring policy acts with noise
    assert res["actions"]["states"] == 64
    for ax in res["actions"]["axes"]:
        assert sum(ax["greedy_hist"]) == pytest.approx(1.0)
        assert 0.0 <= ax["at_low_bound"] + ax["at_high_bound"] <= 1.0
        assert len(ax["q_profile_mean"]) == 21 and np.all(np.isfinite(ax["q_profile_mean"]))
        assert -1.0 <= ax["critic_best_mean"] <= 1.0
