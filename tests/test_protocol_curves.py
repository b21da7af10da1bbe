"""benchmarks/protocol_curves.py on chunks with known answers (no engine, no compile)."""

import csv
import json
import math

import _bench
import numpy as np
import pytest

pc = _bench.load("protocol_curves")


def test_running_mean_weights_chunks_by_their_episodes_and_stops_at_the_window():
    # Catches an unweighted mean of chunk means (chunk 2's 1 episode counted as much as
    # chunk 1's 4) and a window that runs past `window` episodes or stops short of it.
    counts = [0, 4, 1, 5, 5]
    means = [np.nan, 10.0, 20.0, 30.0, 40.0]
    got = pc.running_mean(counts, means, window=5)
    assert math.isnan(got[0])  # nothing finished yet
    assert got[1] == 10.0
    assert got[2] == (4 * 10 + 20) / 5  # both chunks: 5 episodes, weighted
    assert got[3] == 30.0  # chunk 3 alone holds the window
    assert got[4] == 40.0
    got10 = pc.running_mean(counts, means, window=10)
    assert got10[3] == (4 * 10 + 20 + 5 * 30) / 10
    assert got10[4] == (5 * 30 + 5 * 40) / 10  # chunks 3-4 make 10: chunk 2 is left out


def test_early_learning_reads_the_share_of_the_rise_at_the_episode_asked():
    # 5 episodes a chunk; the return steps from 0 to 100 at episode 50 and stays there.
    # At episode 100 the 20-episode mean is 100: all of the rise, reached at episode 70
    # (the first 20-episode window wholly after the step). A rise read against the
    # running average (not the first chunk) or at the wrong chunk would give less.
    counts = [5] * 60
    means = [0.0] * 10 + [100.0] * 50
    r = pc.early_learning(counts, means, window=100, early=100)
    assert r["first_chunk_return"] == 0.0
    assert r["final_running_average"] == 100.0
    assert r["fraction_of_rise_at_100"] == 1.0
    assert r["episode_at_90pct"] == 70
    assert r["episodes"] == 300
    assert "step_at_90pct" not in r  # no steps given, none read
    # The steps played by the chunk that reaches 90%: episode 70 ends chunk 13 (0-based),
    # whose cumulative count is 14 chunks x 250 steps. An index off by one, or the episode
    # count read as steps, gives another number.
    steps = 250 * np.arange(1, 61)
    r = pc.early_learning(counts, means, window=100, early=100, steps=steps)
    assert r["step_at_90pct"] == 3500
    assert pc.early_learning(counts, [5.0] * 60, 100, 100, steps)["step_at_90pct"] is None
    # Learning that comes late: the step at episode 200 leaves episode 100 at none of it.
    late = pc.early_learning(counts, [0.0] * 40 + [100.0] * 20, window=100, early=100)
    assert late["fraction_of_rise_at_100"] == 0.0
    assert late["episode_at_90pct"] == 220
    # A run that never rises (or falls) has no share of a rise and no 90% episode: a
    # fraction of a negative "rise" would read as learning.
    flat = pc.early_learning(counts, [5.0] * 60, window=100, early=100)
    assert flat["episode_at_90pct"] is None
    assert math.isnan(flat["fraction_of_rise_at_100"])
    falls = pc.early_learning(counts, [5.0] * 10 + [-5.0] * 50, window=100, early=100)
    assert math.isnan(falls["fraction_of_rise_at_100"])
    assert falls["episode_at_90pct"] is None


def test_main_writes_a_table_per_variant_from_a_sweep_folder(tmp_path):
    # Catches members read under the wrong variant (the two variants' curves differ).
    (tmp_path / "members").mkdir()
    with open(tmp_path / "summary.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["member", "seed", "variant"])
        for m, (seed, v) in enumerate([(0, "a"), (0, "b"), (1, "a"), (1, "b")]):
            w.writerow([m, seed, v])
            with open(tmp_path / "members" / f"member_{m:03d}.csv", "w", newline="") as g:
                h = csv.writer(g)
                h.writerow(["chunk", "episodes", "episode_reward"])
                for c in range(40):
                    level = 500.0 if v == "a" else 2000.0
                    h.writerow([c, 5, 0.0 if c < 2 else level])
    assert pc.main([str(tmp_path)]) == 0
    out = json.loads((tmp_path / "protocol_curves.json").read_text())
    assert out["by_variant"]["a"]["final_running_average"][0] == 500.0
    assert out["by_variant"]["b"]["final_running_average"][0] == 2000.0
    assert [r["member"] for r in out["members"]["b"]] == [1, 3]
    assert (tmp_path / "protocol_curves.png").stat().st_size > 0
    # A variant's own figure's level is marked for it alone; a name that is no variant is
    # refused (a typo would otherwise leave the default marked without a word).
    assert pc.main([str(tmp_path), "--level", "a=1000", "--xmax", "100"]) == 0
    out = json.loads((tmp_path / "protocol_curves.json").read_text())
    assert out["thesis_levels"] == {"a": 1000.0, "b": 2000.0}
    assert out["xmax"] == 100.0
    with pytest.raises(SystemExit, match="VARIANT in"):
        pc.main([str(tmp_path), "--level", "c=500"])
    # Other seeds in a folder of their own are read with OUT's, from their own folder (its
    # member 0 is not OUT's member 0); a seed in both folders would be counted twice.
    more = tmp_path / "more"
    (more / "members").mkdir(parents=True)
    with open(more / "summary.csv", "w", newline="") as f:
        csv.writer(f).writerows([["member", "seed", "variant"], [0, 2, "a"]])
    with open(more / "members" / "member_000.csv", "w", newline="") as g:
        csv.writer(g).writerows([["chunk", "episodes", "episode_reward"]]
                                + [[c, 5, 0.0 if c < 2 else 800.0] for c in range(40)])  # fmt: skip
    assert pc.main([str(tmp_path), "--members", str(more)]) == 0
    out = json.loads((tmp_path / "protocol_curves.json").read_text())
    a_rows = out["members"]["a"]
    assert [r["seed"] for r in a_rows] == [0, 1, 2]
    assert a_rows[2]["final_running_average"] == 800.0 and a_rows[2]["folder"] == str(more)
    assert out["by_variant"]["a"]["final_running_average"][0] == 600.0  # (500 + 500 + 800) / 3
    with pytest.raises(SystemExit, match="more than one folder"):
        pc.main([str(tmp_path), "--members", str(tmp_path)])


def test_the_ci_over_seeds_leaves_out_runs_without_a_value():
    # Catches a half-width dropped or taken over the wrong count (a None, "never at 90%",
    # or a NaN share counted as a seed): two seeds 1 and 3 give 2 ± t(1) * 1.
    mean, half = pc._ci([1.0, None, 3.0, float("nan")])
    assert mean == 2.0
    assert math.isclose(half, 12.706)
    assert all(math.isnan(v) for v in pc._ci([None, float("nan")]))
