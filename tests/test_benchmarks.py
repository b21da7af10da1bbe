"""The benchmark scripts (they run on the GPU machine only) load and parse their arguments."""

import _bench
import pytest


@pytest.mark.parametrize(
    "name", sorted(p.stem for p in _bench.BENCHMARKS.glob("*.py") if not p.stem.startswith("_"))
)
def test_every_benchmark_script_loads_and_parses(name, capsys):
    """Each benchmark runs only on the GPU machine, where a broken import or argument parser
    costs a device call: each must load and answer --help. Catches a helper removed from
    `_report` or a module renamed under a script."""
    mod = _bench.load(name)
    with pytest.raises(SystemExit) as exit_:
        mod.main(["--help"])
    assert exit_.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_peers_report_compares_at_equal_wall_clock_and_over_seeds():
    """benchmarks/_peers_report: the return at a wall clock is the last snapshot taken by then
    (catches a later policy credited to an earlier time), and the difference over seeds is
    Welch's (its CI equals scipy's Welch test's interval; catches a pooled or a one-sided
    spread, and a peer with one seed given a spread it never had)."""
    import numpy as np
    from scipy import stats

    rep = _bench.load("_peers_report")
    curve = [{"wall_s": 30.0, "reward": 1.0}, {"wall_s": 61.0, "reward": 2.0}]
    assert rep.at_wall(curve, 20.0) is None
    assert rep.at_wall(curve, 60.0) == 1.0 and rep.at_wall(curve, 61.0) == 2.0
    a, b = [280.0, 284.0, 279.0], [287.0, 290.0]
    d = rep.difference(a, b)
    res = stats.ttest_ind(a, b, equal_var=False)
    lo, hi = res.confidence_interval(0.95)
    np.testing.assert_allclose(d["ci95"], [lo, hi], rtol=1e-9)
    assert d["mean"] == pytest.approx(np.mean(a) - np.mean(b)) and d["spread_of"] == "both"
    one = rep.difference(a, [287.0])
    assert one["spread_of"] == "vicjax"
    half = stats.t.ppf(0.975, 2) * np.std(a, ddof=1) / np.sqrt(3)
    np.testing.assert_allclose(one["ci95"], [one["mean"] - half, one["mean"] + half])


def test_peers_report_times_follow_the_budget_and_the_gpu_rows_are_compared():
    """The equal-wall-clock columns are fractions of the runs' budget (catches a GPU's 150-s
    runs judged at 1-15 min, where every cell is its final policy), and on the GPU's runs the
    aims compare vicjax's `gpu` row (catches aims silently empty there)."""
    rep = _bench.load("_peers_report")
    assert rep.at_times(900.0) == [("1 min", 60.0), ("2 min", 120.0), ("5 min", 300.0),
                                   ("10 min", 600.0), ("15 min", 900.0)]  # fmt: skip
    assert [label for label, _ in rep.at_times(150.0)] == ["10 s", "20 s", "50 s", "100 s",
                                                           "150 s"]  # fmt: skip
    assert rep.main_setting({"vicjax_td3/gpu": {}, "brax_sac/gpu": {}}) == "gpu"
    assert rep.main_setting({"vicjax_td3/suited": {}, "vicjax_td3/gpu": {}}) == "suited"
