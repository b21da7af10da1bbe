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


def test_finger_link_reads_the_thesis_point_above_the_tcp_and_ends_the_return_at_arrival():
    """A TCP that rises to 4 cm below its goal and stays: at the TCP it never arrives, at a
    point 5.6 cm above it arrives at the step where the TCP passes 9.1 cm below, and holds.
    Catches the offset's sign flipped (the point read below the TCP: no arrival), the return
    summed past the first arrival (the thesis's episode ends there) and held read anywhere but
    the last hold_steps steps."""
    from types import SimpleNamespace

    import numpy as np

    fl = _bench.load("finger_link")
    env = SimpleNamespace(success_dist=0.035, hold_steps=5, dist_scale=100.0,
                          success_bonus=2000.0, axis_bonus=0.0, axis_tol=0.01)  # fmt: skip
    z = np.concatenate([np.linspace(-0.20, -0.04, 17), np.full(13, -0.04)])  # 30 steps
    pos = np.zeros((30, 1, 3))
    pos[:, 0, 2] = z
    goal = np.zeros((1, 3))
    up_, down = (0.0, fl.CODE_OFFSET), (0.0, -fl.CODE_OFFSET)
    side = (0.032, fl.CODE_OFFSET)
    per = fl.measured(pos, goal, [(0.0, 0.0), up_, down, side], env)
    assert not per[(0.0, 0.0)]["success"][0] and not per[(0.0, 0.0)]["held"][0]
    assert per[(0.0, 0.0)]["return"][0] == pytest.approx(-100.0 * np.abs(z).sum())
    up = per[up_]
    first = int(np.argmax(np.abs(z + fl.CODE_OFFSET) <= 0.035))
    assert up["success"][0] and up["held"][0]
    want = -100.0 * np.abs(z[: first + 1] + fl.CODE_OFFSET).sum() + 2000.0
    assert up["return"][0] == pytest.approx(want)
    assert not per[down]["success"][0]
    # 3.2 cm to the side: within 3.5 cm as it passes the goal's height, 3.58 cm off at rest
    # (1.6 cm above): arrived, not held (a lateral offset dropped would hold)
    assert per[side]["success"][0] and not per[side]["held"][0]
    assert fl.CODE_OFFSET == pytest.approx(0.056)
    assert fl.name(0.0, 0.0) == "tcp" and fl.name(-0.0175, 0.056) == "x-1.75cm z+5.6cm"


def test_finger_link_reads_every_round_of_a_member_judged_in_several(monkeypatch, tmp_path):
    """A member of one environment (the thesis's protocol) is judged in as many rounds as
    episodes: the reading must take every round's path, goal and mass, in order. Catches the
    first round read alone (one episode of two: refused, or the by-mass rows of round 0's
    mass only) and a round's goal paired with another round's path."""
    from types import SimpleNamespace

    import numpy as np

    fl = _bench.load("finger_link")
    env = SimpleNamespace(success_dist=0.035, hold_steps=5, dist_scale=100.0,
                          success_bonus=2000.0, axis_bonus=0.0, axis_tol=0.01,
                          measure_offset=(0.0, 0.0, 0.0))  # fmt: skip
    steps = 10
    # round 0 sits on its goal (arrives, holds); round 1 sits 10 cm under its own goal
    rounds = [
        SimpleNamespace(frames=SimpleNamespace(pos=np.zeros((steps, 1, 3))),
                        goal=np.zeros((1, 3)), mass=np.array([1.5])),
        SimpleNamespace(frames=SimpleNamespace(pos=np.full((steps, 1, 3), 0.5)),
                        goal=np.array([[0.5, 0.5, 0.6]]), mass=np.array([3.5])),
    ]  # fmt: skip
    ret1 = -100.0 * 0.1 * steps
    result = {"episodes": 2, "success_rate": 0.5, "held_rate": 0.5,
              "episode_reward": (2000.0 + ret1) / 2}  # fmt: skip
    config = SimpleNamespace(hyper=lambda: SimpleNamespace(env=env))
    judged = SimpleNamespace(rounds=tuple(rounds), episodes=rounds[0], result=result, config=config)
    monkeypatch.setattr(fl.evaluation, "judge", lambda *a, **k: judged)
    row = fl.one(tmp_path / "member_000", None, [(0.0, fl.CODE_OFFSET)])
    assert row["episodes"] == 2
    tcp = row["at"]["tcp"]
    assert tcp["success"] == 0.5 and tcp["return"] == pytest.approx((2000.0 + ret1) / 2)
    assert tcp["by_mass"]["1_2kg"]["success"] == 1.0 and tcp["by_mass"]["3_4kg"]["success"] == 0.0
    # the point 5.6 cm up: round 0's is 5.6 cm above its goal, round 1's 4.4 cm under its
    # own: neither arrives
    assert row["at"]["z+5.6cm"]["success"] == 0.0


def test_finger_link_keeps_rows_by_member_folder_so_other_seeds_sweeps_are_read(
    monkeypatch, tmp_path
):
    """Members of another seeds' sweep share names (member_000) with the first sweep's:
    keying the kept rows by name alone skipped them as done. Catches that, and a rerun that
    judges a kept member again (rows written before folders were kept match by name)."""
    import json

    fl = _bench.load("finger_link")
    calls = []

    def fake(member, constant, offsets):
        calls.append(str(member))
        at = {"tcp": {"success": 1.0, "held": 1.0, "return": 0.0, "by_mass": {}}}
        return {"member": member.name, "path": str(member), "variant": None,
                "policy": "learned", "episodes": 1, "at": at}  # fmt: skip

    monkeypatch.setattr(fl, "one", fake)
    a, b = tmp_path / "a" / "members" / "member_000", tmp_path / "b" / "members" / "member_000"
    out = tmp_path / "f.json"
    args = ["--offsets", "5.6", "--lateral", "0", "--out", str(out)]
    assert fl.main([str(a), *args]) == 0
    # the other seeds' member_000 is read on the next run; the kept one is not judged again
    assert fl.main([str(a), str(b), *args]) == 0
    assert calls == [str(a), str(b)]
    # a row of before (no folder) still counts as its member done
    d = json.loads(out.read_text())
    d["rows"] = [{k: v for k, v in d["rows"][0].items() if k != "path"}]
    out.write_text(json.dumps(d))
    c = tmp_path / "c" / "members" / "member_000"
    assert fl.main([str(c), *args]) == 0
    assert calls == [str(a), str(b)]
