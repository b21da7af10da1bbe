"""`python -m vicjax.train`: every output of the smoke run, kill-and-resume equality, exit
status 2 on bad input with nothing written, and no flax/optax/brax import. The runs are in
this process (sharing the smoke run's compiled programs); only the run that is killed is a
subprocess."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vicjax import checkpoint, tb
from vicjax import config as vcfg
from vicjax import train as vtrain

from conftest import SMOKE

ROOT = Path(__file__).resolve().parents[1]
SMOKE = str(SMOKE)
pytestmark = pytest.mark.xdist_group("smoke")


def _train(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "vicjax.train", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **kw,
    )


def test_smoke_run_writes_every_output(smoke_run):
    """Catches a missing or malformed output of the main job (config, metrics rows per
    chunk, TensorBoard events, checkpoint meta, eval.json) and a silent compile."""
    out, log = smoke_run
    assert "steps/s" in log and "success" in log and "left ~" in log
    assert "compiling the training program" in log and "compiled in" in log
    from vicjax import config as vcfg

    assert vcfg.load(out / "config.toml") == vcfg.load(SMOKE)
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4  # 40 iterations in chunks of 10
    for col in (
        "env_steps",
        "wall_s",
        "episode_reward",
        "success_rate",
        "dist_x",
        "dist_y",
        "dist_z",
    ):
        assert col in rows[0]
    assert [int(r["env_steps"]) for r in rows] == [80, 160, 240, 320]
    events = list((out / "tb").glob("events.out.tfevents.*"))
    assert len(events) == 1
    scalars = tb.read_scalars(events[0])
    assert [s for s, _ in scalars] == [80, 160, 240, 320]
    assert "success_rate" in scalars[0][1]
    meta = checkpoint.read_meta(out / "checkpoints" / "last.npz")
    assert meta["chunk"] == 3 and meta["iteration"] == 40
    ev = json.loads((out / "eval.json").read_text())
    assert ev["episodes"] >= 8 and 0.0 <= ev["success_rate"] <= 1.0
    assert set(ev["success_by_mass"]) == {"1_2kg", "2_3kg", "3_4kg"}
    assert ev["final_distance_m"] > 0
    b = ev["baselines"]  # the same episodes for learned, random and the best constant
    assert b["episodes"] == ev["episodes"] and b["learned"]["success"] == ev["success_rate"]
    assert len(b["best_constant"]["stiffness_n_per_m"]) == 3
    assert set(b["learning_gain"]) == {"success", "held", "reward"}
    assert not list(out.rglob("*.tmp"))  # atomic writes leave no temporaries
    assert (out / "curves.png").stat().st_size > 10_000


def _leaves(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files if k != "meta"}


def _rows(path, drop=("wall_s", "env_steps_per_s")):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def test_kill_after_checkpoint_and_resume_equals_uninterrupted(tmp_path, smoke_run, capsys):
    """A run killed (SIGKILL) after a checkpoint and resumed equals the uninterrupted run
    bitwise: catches a checkpoint that misses part of the state (key, replay position,
    iteration), metrics rows duplicated or lost on resume, and a non-atomic checkpoint."""
    extra = ["--set", "train.iterations=60", "--set", "train.checkpoint_every=1"]
    extra += ["--set", "train.baselines=false"]  # the final evaluation is compared, not them
    full = tmp_path / "full"
    assert vtrain.main(["--config", SMOKE, "--out", str(full), *extra]) == 0

    cut = tmp_path / "cut"
    p = _train("--config", SMOKE, "--out", str(cut), *extra, start_new_session=True)
    ck = cut / "checkpoints" / "last.npz"
    deadline = time.time() + 600
    while time.time() < deadline:
        if ck.exists():
            try:
                if checkpoint.read_meta(ck)["chunk"] >= 2:
                    break
            except checkpoint.CheckpointError:
                pass  # mid-rename on some filesystems; look again
        if p.poll() is not None:
            pytest.fail("run ended before it could be killed:\n" + p.stdout.read())
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert checkpoint.read_meta(ck)["chunk"] < 5, "the kill came too late to test resuming"
    assert not (cut / "eval.json").exists()

    assert vtrain.main(["--config", SMOKE, "--out", str(cut), *extra, "--resume"]) == 0

    a, b = _leaves(full / "checkpoints" / "last.npz"), _leaves(ck)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert _rows(full / "metrics.csv") == _rows(cut / "metrics.csv")
    timing = ("wall_s_total", "wall_s_train", "compile_s", "eval_s")
    ea = {k: v for k, v in json.loads((full / "eval.json").read_text()).items() if k not in timing}
    eb = {k: v for k, v in json.loads((cut / "eval.json").read_text()).items() if k not in timing}
    assert ea == eb


def _main(capsys, *argv):
    capsys.readouterr()
    code = vtrain.main(list(argv))
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize(
    "override, needle",
    [
        ("td3.lrr=1", "td3.lrr"),
        ("td3.batch_size=1.5", "td3.batch_size"),
        ("env.mass_range=[3.0, 1.0]", "env.mass_range"),
        ("env.mass_range=[1.0, 5.5]", "env.mass_range"),
        ("td3.batch_size=4096", "td3.batch_size"),
    ],
)
def test_bad_config_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, override, needle):
    out = tmp_path / "run"
    code, err = _main(capsys, "--config", SMOKE, "--set", override, "--out", str(out))
    assert code == 2 and len(err) == 1 and needle in err[0]
    assert not out.exists()


def test_missing_config_exits_2(tmp_path, capsys):
    code, err = _main(capsys, "--config", str(tmp_path / "none.toml"), "--out", str(tmp_path / "r"))
    assert code == 2 and len(err) == 1 and "none.toml" in err[0]
    assert not (tmp_path / "r").exists()


def test_corrupt_checkpoint_exits_2_and_writes_nothing(tmp_path, capsys):
    from vicjax import config as vcfg

    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)
    (out / "config.toml").write_text(vcfg.to_toml(vcfg.load(SMOKE)))
    bad = out / "checkpoints" / "last.npz"
    bad.write_bytes(b"PK\x03\x04 this is not a checkpoint")
    before = sorted(p.name for p in out.rglob("*"))
    code, err = _main(capsys, "--config", SMOKE, "--out", str(out), "--resume")
    assert code == 2 and len(err) == 1 and "last.npz" in err[0]
    assert sorted(p.name for p in out.rglob("*")) == before


def test_existing_run_is_not_overwritten(smoke_run, capsys):
    out, _ = smoke_run
    code, err = _main(capsys, "--config", SMOKE, "--out", str(out))
    assert code == 2 and "already holds a run" in err[0]


def test_train_imports_no_flax_optax_brax():
    code = (
        "import sys, vicjax.train, vicjax.trainer\n"
        "bad = [m for m in ('flax', 'optax', 'brax') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_evaluate_cli_writes_eval_and_plots(smoke_run, tmp_path, capsys):
    """`python -m vicjax.evaluate` on the smoke run: catches an evaluation that loads the
    wrong checkpoint, counts more than each environment's first episode, or writes no plots;
    a bad run folder exits 2 with one line."""
    from vicjax import evaluate

    out, _ = smoke_run
    dest = tmp_path / "eval"
    # (the baselines' own path is the training's, checked on the smoke run's eval.json)
    assert evaluate.main([str(out), "--episodes", "8", "--out", str(dest), "--no-baselines"]) == 0
    assert not (dest / "episodes.mp4").exists()  # only with --video
    ev = json.loads((dest / "eval.json").read_text())
    assert ev["episodes"] == 8 and ev["iteration"] == 40 and "baselines" not in ev
    assert set(ev["success_by_mass"]) <= {"1_2kg", "2_3kg", "3_4kg"}
    # the same policy and evaluation keys as training's own evaluation: the same result
    trained = json.loads((out / "eval.json").read_text())
    assert ev["success_rate"] == trained["success_rate"]
    assert ev["episode_reward"] == pytest.approx(trained["episode_reward"], rel=1e-6)
    k = ev["stiffness_by_mass_n_per_m"]
    assert k and all(len(v) == 3 and all(0.0 <= x <= 1200.0 for x in v) for v in k.values())
    for png in ("trajectories.png", "distance_per_axis.png", "stiffness.png"):
        assert (dest / png).stat().st_size > 10_000
    capsys.readouterr()
    assert evaluate.main([str(tmp_path / "none")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    # --constant: the controller under one action per axis instead of the actor (catches the
    # actor used anyway, or the axes' order lost): K = 0..1200 N/m linear in a
    const = tmp_path / "const"
    args = [str(out), "--episodes", "8", "--out", str(const), "--no-baselines"]
    assert evaluate.main([*args, "--constant", "1", "-0.5", "0"]) == 0
    ev = json.loads((const / "eval.json").read_text())
    assert ev["policy"] == {"constant_action": [1.0, -0.5, 0.0]}
    for v in ev["stiffness_by_mass_n_per_m"].values():
        np.testing.assert_allclose(v, [1200.0, 300.0, 600.0], rtol=1e-5)
    capsys.readouterr()
    assert evaluate.main([*args, "--constant", "1.5"]) == 2
    assert "--constant" in capsys.readouterr().err
    # --set: other episodes for the same policy (catches the override dropped: 8 episodes of
    # 1-4 kg would fill more than one bin) and a contract field let through
    heavy = tmp_path / "heavy"
    args = [str(out), "--episodes", "8", "--out", str(heavy), "--no-baselines"]
    assert evaluate.main([*args, "--set", "env.mass_range=[3.9, 3.9]"]) == 0
    ev = json.loads((heavy / "eval.json").read_text())
    assert set(ev["success_by_mass"]) == {"3_4kg"} and ev["judged_with"]
    assert vcfg.load(heavy / "eval_config.toml").env.mass_range == (3.9, 3.9)
    capsys.readouterr()
    assert evaluate.main([*args, "--set", 'env.obs="thesis"']) == 2
    err = capsys.readouterr().err
    assert "env.obs" in err and len(err.strip().splitlines()) == 1


def test_evaluate_judges_the_policy_in_the_other_engine(smoke_run, tmp_path, capsys):
    """`--engine mjx` on the smoke run (trained on C MuJoCo): eval.json names both engines,
    sim_to_sim.json puts both on the same episodes (same masses), and the same policy does the
    same there (the engines agree, tests/test_engines.py), so every paired difference's CI
    holds 0 and the final distances agree to a millimetre. Catches an evaluation on the
    training's engine under the other's name, episodes drawn differently per engine (the
    masses would differ: side_by_side refuses), and a wrong pairing of the two; with
    `--no-sim-to-sim`, the asked engine's judging alone."""
    from vicjax import evaluate

    out, _ = smoke_run
    dest = tmp_path / "mjx"
    args = [str(out), "--engine", "mjx", "--episodes", "8", "--out", str(dest), "--no-baselines"]
    assert evaluate.main(args) == 0
    printed = capsys.readouterr().out
    ev = json.loads((dest / "eval.json").read_text())
    assert (ev["engine"], ev["trained_engine"]) == ("mjx", "mujoco")
    both = json.loads((dest / "sim_to_sim.json").read_text())
    assert both["reference"] == "mujoco" and list(both["settings"]) == ["mujoco", "mjx"]
    assert both["episodes"] == 8
    assert both["settings"]["mjx"]["success"] == ev["success_rate"]
    diff = both["settings"]["mjx"]["minus_reference"]
    for k in ("success", "held", "final_distance_m"):
        lo, hi = diff[k]["ci95"]
        assert lo - 1e-9 <= 0.0 <= hi + 1e-9, (k, diff[k])
    assert abs(diff["final_distance_m"]["mean"]) < 1e-3
    assert "| mjx | all |" in printed
    own = json.loads((out / "eval.json").read_text())
    assert both["settings"]["mujoco"]["success"] == own["success_rate"]
    # --no-sim-to-sim: the asked engine alone (its programs are the ones above), the same
    # judging there; catches the flag ignored or skipping the asked engine instead of the home
    alone = tmp_path / "mjx_alone"
    assert evaluate.main([*args[:-2], str(alone), "--no-baselines", "--no-sim-to-sim"]) == 0
    assert "| mjx | all |" not in capsys.readouterr().out
    assert not (alone / "sim_to_sim.json").exists()
    ev2 = json.loads((alone / "eval.json").read_text())
    assert ev2["engine"] == "mjx"
    for k in ("success_rate", "held_rate", "final_distance_m", "episode_reward"):
        assert ev2[k] == ev[k], k


def test_evaluate_video_renders_the_evaluated_episodes(smoke_run, tmp_path):
    """`--video` writes an MP4 (and a GIF) of the evaluation's own episodes: one frame for
    the reset state and one per step of each first episode. Catches frames from the wrong
    mask (steps after an episode ended) and a video of other states than those evaluated."""
    import imageio.v3 as iio

    from vicjax import evaluate

    from conftest import require_render

    require_render()
    out, _ = smoke_run
    dest = tmp_path / "video"
    args = [str(out), "--episodes", "8", "--out", str(dest), "--video", "--video-episodes", "2"]
    args.append("--no-baselines")
    assert evaluate.main(args) == 0
    frames = list(iio.imiter(dest / "episodes.mp4"))
    # the smoke episodes last at most episode_steps = 10 steps: 2 to 22 frames in all
    assert 2 <= len(frames) <= 22 and frames[0].std() > 10
    assert (dest / "episodes.gif").stat().st_size > 1000
