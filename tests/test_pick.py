"""The full pick chains an approach policy, the scripted grasp and a lift policy."""

import csv
import json

import numpy as np
import pytest

from vicjax import config as vcfg
from vicjax import pick

from conftest import SMOKE, render_unavailable

pytestmark = pytest.mark.xdist_group("smoke")


def _approach_run(path, smoke_run):
    """An approach run folder: the smoke run's config with the approach phase, and its
    checkpoint (the policy is only read through its actor, whose shapes are the same)."""
    src, _ = smoke_run
    cfg = vcfg.load(SMOKE, ['env.phase="approach"', "env.success_dist=0.025"])
    (path / "checkpoints").mkdir(parents=True)
    (path / "config.toml").write_text(vcfg.to_toml(cfg))
    (path / "checkpoints" / "last.npz").write_bytes((src / "checkpoints" / "last.npz").read_bytes())
    return path


def test_pick_chains_stages_and_reports_by_mass(tmp_path, capsys, smoke_run):
    """Catches the stages chained wrongly (a grasp without a successful approach, a full
    success without a lift), masses reported in the wrong bins, and runs given the wrong
    way round."""
    a = _approach_run(tmp_path / "approach", smoke_run)
    lift, _ = smoke_run
    # the runs the wrong way round: refused with one line, nothing written
    assert pick.main(["--approach", str(lift), "--lift", str(a), "--episodes", "4"]) == 2
    assert "env.phase is 'lift'" in capsys.readouterr().err
    assert not (a / "pick.json").exists() and not (lift / "pick.json").exists()

    out = tmp_path / "pick.json"
    argv = ["--approach", str(a), "--lift", str(lift), "--episodes", "4", "--out", str(out)]
    video = render_unavailable() is None  # the video where this machine can render
    assert pick.main([*argv, "--video", "--video-episodes", "1"] if video else argv) == 0
    assert out.with_suffix(".mp4").exists() == video
    res = json.loads(out.read_text())
    assert res["episodes"] == 4
    assert sum(b["episodes"] for b in res["success_by_mass"].values()) == 4
    for k in ("full", "approach", "grasp", "lift"):
        assert 0.0 <= res[f"{k}_success_rate"] <= 1.0
    assert res["full_success_rate"] <= min(res["grasp_success_rate"], res["lift_success_rate"])
    assert res["grasp_success_rate"] <= res["approach_success_rate"]
    assert sum(res["causes"].values()) == pytest.approx(1.0)
    assert res["causes"]["success"] == pytest.approx(res["full_success_rate"])
    # each episode's cause beside it, agreeing with the rates: catches a per-episode table
    # that mislabels or drops episodes
    with open(tmp_path / "pick_episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == [0, 1, 2, 3]
    for name, rate in res["causes"].items():
        assert sum(r["cause"] == name for r in rows) == pytest.approx(4 * rate)
    # whole approach episodes ran: the arm ended somewhere finite, near the workspace
    assert np.isfinite(res["mean_lateral_offset_m"]) and res["mean_lateral_offset_m"] < 1.0


def test_pick_stage_logic():
    """grasp needs a successful approach inside the finger clearance; full needs grasp and lift."""
    out = {
        "mass": np.array([1.5, 2.5, 3.5, 3.9]),
        "approach": np.array([True, True, False, True]),
        "grasp": np.array([True, False, False, True]),
        "lift": np.array([True, True, True, False]),
        "full": np.array([True, False, False, False]),
        "lateral_m": np.array([0.0, 0.03, 0.0, 0.01]),
        "lift_held": np.array([True, True, False, False]),
        "dropped": np.array([False, False, False, True]),
        "diverged": np.array([False, False, False, False]),
        "slip_m": np.array([0.001, 0.0, 0.0, 0.02]),
    }
    res = pick.summarise(out)
    # one cause per episode, the first that applies: success, a lateral miss outside the
    # clearance, a missed approach (which outranks its lift's success), a drop
    assert res["causes"] == {
        "success": 0.25, "missed_approach": 0.25, "outside_clearance": 0.25, "dropped": 0.25,
        "diverged": 0.0, "timeout": 0.0,
    }  # fmt: skip
    assert sum(res["causes_by_mass"]["3_4kg"].values()) == pytest.approx(1.0)
    assert res["slip_rate_given_grasp"] == 0.0  # the 2 cm offset growth dropped: not a slip
    assert res["lift_held_rate_given_grasp"] == 0.5 and res["full_held_rate"] == 0.25
    assert res["full_success_rate"] == 0.25
    assert res["success_by_mass"]["3_4kg"] == {
        "episodes": 2,
        "full": 0.0,
        "approach": 0.5,
        "lift": 0.5,
    }
    assert res["lift_success_given_grasp"] == 0.5
    # the per-episode table names each episode's own cause (pick_episodes.csv)
    rows = pick.episode_rows(out)
    assert [r["cause"] for r in rows] == [
        "success", "outside_clearance", "missed_approach", "dropped"
    ]  # fmt: skip
    assert [r["mass_kg"] for r in rows] == [1.5, 2.5, 3.5, 3.9]
