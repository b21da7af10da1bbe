"""benchmarks/study_table.py on a sweep folder written by hand, with known answers."""

import csv
import json
import math

import _bench
import numpy as np
import pytest

from vicjax.runner import METRIC_COLUMNS

study_table = _bench.load("study_table")

SUMMARY = ["member", "seed", "variant", "env.controller", "success_rate", "eval_success_rate"]
SUMMARY += ["eval_held_rate", "eval_random_success_rate", "eval_best_constant_success_rate"]
SUMMARY += ["learning_gain", "eval_episode_reward", "eval_overshoot_m", "best_constant_stiffness"]
SUMMARY += ["learning_gain_reward"]


def _write(out, members, every=64):
    """members: (seed, variant, controller, greedy success, [(chunk episodes, success)]);
    chunk k ends at iteration every * (k + 1) (the time limit: the thesis's 50)."""
    (out / "members").mkdir(parents=True)
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=SUMMARY, extrasaction="ignore")
        w.writeheader()
        for i, (seed, variant, ctrl, greedy, chunks) in enumerate(members):
            w.writerow(
                {
                    "member": i,
                    "seed": seed,
                    "variant": variant,
                    "env.controller": ctrl,
                    "success_rate": chunks[-1][1],
                    "eval_success_rate": greedy,
                    "eval_held_rate": greedy / 2,
                    "eval_random_success_rate": 0.1,
                    "eval_best_constant_success_rate": 0.5,
                    "learning_gain": greedy - 0.5,
                    "learning_gain_reward": 100 * greedy - 50,
                    "eval_episode_reward": 1000 * greedy,
                    "eval_overshoot_m": "",  # blank: a setting that left it out
                    "best_constant_stiffness": "[1, 2, 3]",
                }
            )
            with open(out / "members" / f"member_{i:03d}.csv", "w", newline="") as g:
                c = csv.DictWriter(g, fieldnames=METRIC_COLUMNS, extrasaction="ignore")
                c.writeheader()
                for k, (episodes, success) in enumerate(chunks):
                    c.writerow(
                        {
                            "chunk": k,
                            "iteration": every * (k + 1),
                            "episodes": episodes,
                            "success_rate": success,
                            "episode_reward": 2000 * success,
                            "success_1_2kg": success,
                        }
                    )


def test_groups_by_every_swept_column_and_averages_over_seeds(tmp_path):
    # Bug caught: members of different settings pooled (grouping by `variant` alone would
    # mix vic and fixed here), or the seeds' mean / CI taken over the wrong members.
    _write(
        tmp_path,
        [
            (0, "code", "vic", 1.0, [(10, 0.2), (20, 0.95)]),
            (1, "code", "vic", 0.8, [(10, 0.2), (20, 0.5)]),
            (0, "code", "fixed", 0.2, [(10, 0.1), (20, 0.1)]),
            (1, "code", "fixed", 0.4, [(10, 0.1), (20, 0.1)]),
        ],
    )
    r = study_table.table(tmp_path)
    assert sorted(r) == ["code fixed", "code vic"]
    vic, fixed = r["code vic"], r["code fixed"]
    assert vic["seeds"] == [0, 1] and vic["eval_success_rate"]["seeds"] == 2
    assert math.isclose(vic["eval_success_rate"]["mean"], 0.9)
    assert math.isclose(fixed["eval_success_rate"]["mean"], 0.3)
    assert math.isclose(fixed["learning_gain"]["mean"], -0.2)
    # the return gain is its own column, not success's read twice
    assert math.isclose(fixed["learning_gain_reward"]["mean"], -20.0)
    # two seeds: t(1) = 12.706 times the standard error
    half = 12.706 * math.sqrt(0.02) / math.sqrt(2)
    lo, hi = vic["eval_success_rate"]["ci95"]
    assert math.isclose((hi - lo) / 2, half, rel_tol=1e-3)
    assert math.isnan(vic["eval_overshoot_m"]["mean"])  # blank stays unknown, not zero
    assert math.isclose(vic["last_reward"]["mean"], 2000 * (0.95 + 0.5) / 2)
    assert "| code vic | 0.900 ±" in study_table.markdown(r)
    assert "| 300 ± 1271 | -20.0 ± 127.1 |" in study_table.markdown(r)


def test_episodes_to_learn_counts_the_episodes_before_the_first_learned_chunk(tmp_path):
    # Bug caught: the learned chunk's own episodes counted (30 + 40 instead of 30), a seed that
    # never learned counted as 0 episodes, or the first chunk's success read as the last's.
    _write(
        tmp_path,
        [
            (0, "v", "vic", 1.0, [(10, 0.1), (20, 0.5), (40, 0.9), (50, 0.2)]),
            (1, "v", "vic", 1.0, [(5, 0.95), (5, 1.0), (5, 1.0), (5, 1.0)]),
            (2, "v", "vic", 0.0, [(10, 0.1), (10, 0.1), (10, 0.1), (10, 0.89)]),
        ],
    )
    r = study_table.table(tmp_path)["v vic"]
    assert r["learned_seeds"] == 2
    assert math.isclose(r["episodes_to_learn"]["mean"], (30 + 0) / 2)
    assert math.isclose(r["first_success"]["mean"], (0.1 + 0.95 + 0.1) / 3)
    assert math.isclose(r["last_success"]["mean"], (0.2 + 1.0 + 0.89) / 3)
    assert math.isclose(r["last_success_1_2kg"]["mean"], (0.2 + 1.0 + 0.89) / 3)


def test_chunks_before_the_time_limit_are_not_taken_for_learning(tmp_path):
    # Bug caught: a chunk that ends before the 50-step limit counts only the episodes that
    # ended by success (its rate is 1 whatever the policy); taking it as "learned at 0
    # episodes" or as the first chunk's success reports learning where there is none.
    _write(
        tmp_path,
        [(0, "v", "vic", 0.0, [(4, 1.0), (4, 1.0), (4, 1.0), (30, 0.3), (30, 0.95)])],
        every=16,
    )
    r = study_table.table(tmp_path)["v vic"]
    assert math.isclose(r["first_success"]["mean"], 0.3)  # chunk 4 (iteration 64) is the first
    assert math.isclose(r["episodes_to_learn"]["mean"], 4 + 4 + 4 + 30)


def test_other_seeds_folders_join_and_the_paired_difference_is_taken_seed_by_seed(tmp_path):
    # Bugs caught: another folder's members read from OUT's members/ (its member 0 is not
    # OUT's member 0), a seed in two folders counted twice, and the paired difference taken
    # between seeds that do not match (or over seeds one variant lacks).
    a, b = tmp_path / "a", tmp_path / "b"
    _write(
        a,
        [
            (0, "c", "vic", 1.0, [(10, 1.0)]),
            (0, "c", "fixed", 0.5, [(10, 0.5)]),
            (1, "c", "vic", 0.75, [(10, 0.5)]),
            (1, "c", "fixed", 0.5, [(10, 0.5)]),
        ],
    )
    _write(
        b,
        [
            (2, "c", "vic", 0.25, [(10, 0.2)]),
            (2, "c", "fixed", 0.5, [(10, 0.5)]),
            (3, "c", "vic", 1.0, [(10, 1.0)]),
        ],
    )
    r = study_table.table(a, [b])
    assert r["c vic"]["seeds"] == [0, 1, 2, 3]
    assert math.isclose(r["c vic"]["last_success"]["mean"], (1.0 + 0.5 + 0.2 + 1.0) / 4)
    p = study_table.paired(study_table.read_members(a, [b]), "c vic", "c fixed")
    assert p["seeds"] == [0, 1, 2]  # seed 3 has no fixed member
    assert p["return"]["per_seed"] == [500.0, 250.0, -250.0]
    assert math.isclose(p["return"]["mean"], 500 / 3)
    assert p["success"]["per_seed"] == [0.5, 0.25, -0.25]
    half = 4.303 * float(np.std([500, 250, -250], ddof=1)) / math.sqrt(3)
    assert math.isclose(p["return"]["ci95"][1] - p["return"]["mean"], half, rel_tol=1e-9)
    with pytest.raises(ValueError, match="more than one folder"):
        study_table.read_members(a, [a])
    with pytest.raises(ValueError, match="no variant"):
        study_table.paired(study_table.read_members(a), "c vic", "c pd")
    assert study_table.main([str(a), "--members", str(b), "--paired", "c vic", "c fixed",
                             "--out", str(tmp_path / "t.json")]) == 0  # fmt: skip
    assert json.loads((tmp_path / "t_paired.json").read_text())[0]["seeds"] == [0, 1, 2]
