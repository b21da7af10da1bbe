"""The paired statistics every comparison uses (vicjax.stats), against NumPy written out."""

import numpy as np
import pytest

from vicjax import stats


def test_paired_gain_is_the_paired_mean_with_its_normal_ci_per_row_and_under_a_mask():
    """One row: the mean of a - b and mean +- 1.96 s / sqrt(n) (s with ddof 1); a batch of
    rows (a sweep's members) gives each row's own; a mask keeps the episodes it marks along
    the episodes' axis. Catches the CI with ddof 0 or without sqrt(n), rows pooled into one
    mean, and a mask applied to the members' axis instead of the episodes'."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(3, 40)), rng.normal(size=(3, 40))
    d = a - b
    half = 1.96 * d.std(-1, ddof=1) / np.sqrt(40)
    g = stats.paired_gain(a, b)
    np.testing.assert_allclose(g["mean"], d.mean(-1))
    np.testing.assert_allclose(g["ci95"][0], d.mean(-1) - half)
    np.testing.assert_allclose(g["ci95"][1], d.mean(-1) + half)
    assert g["episodes"] == 40
    for i in range(3):
        one = stats.paired_gain(a[i], b[i])
        assert isinstance(one["mean"], float) and one["mean"] == pytest.approx(g["mean"][i])
        assert one["ci95"] == pytest.approx([g["ci95"][0][i], g["ci95"][1][i]])
    mask = np.arange(40) % 3 == 0
    m = stats.paired_gain(a[0], b[0], mask)
    kept = d[0][mask]
    assert m["episodes"] == mask.sum() and m["mean"] == pytest.approx(kept.mean())
    assert m["ci95"][1] - m["mean"] == pytest.approx(1.96 * kept.std(ddof=1) / np.sqrt(kept.size))
    rows = stats.paired_gain(a, b, mask)
    np.testing.assert_allclose(rows["mean"], d[:, mask].mean(-1))
    lone = stats.paired_gain(a[0], b[0], np.arange(40) == 5)  # one episode: no interval
    assert lone["mean"] == pytest.approx(d[0, 5]) and np.isnan(lone["ci95"][0])
    none = stats.paired_gain(a[0], b[0], np.zeros(40, bool))
    assert none["episodes"] == 0 and np.isnan(none["mean"])


def test_outcomes_read_return_held_and_success_as_float64():
    """Catches the return read from the last step's reward, or held and success swapped."""

    class End:
        episode_return = np.array([1.5, -2.0], np.float32)
        held = np.array([True, False])
        success = np.array([False, True])

    o = stats.outcomes(End())
    assert list(o) == list(stats.OUTCOMES)
    np.testing.assert_array_equal(o["reward"], [1.5, -2.0])
    np.testing.assert_array_equal(o["held"], [1.0, 0.0])
    np.testing.assert_array_equal(o["success"], [0.0, 1.0])
    assert all(v.dtype == np.float64 for v in o.values())
