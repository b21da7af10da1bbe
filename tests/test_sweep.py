"""Sweeps: grid expansion, bad specs, and member i of a vmapped sweep equals a single run."""

import csv
import json
from pathlib import Path

import jax
import numpy as np
import pytest

from vicjax import config as vcfg
from vicjax import programs, runner, sweep

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke_sweep.toml"
pytestmark = pytest.mark.xdist_group("smoke")  # beside the smoke run: its programs are shared


def test_grid_expands_as_written():
    """Catches members in the wrong order, a swept value not reaching its member's config,
    and traced keys (seed, lr, controller) splitting programs or structural ones not."""
    grid = 'sweep.grid={"td3.lr"=[1e-3, 3e-4], "env.controller"=["vic", "pd"]}'
    members = sweep.expand(vcfg.load(SMOKE, [grid]))
    assert len(members) == 2 * 2 * 2
    assert [(m.seed, m.values["td3.lr"], m.values["env.controller"]) for m in members[:4]] == [
        (0, 1e-3, "vic"),
        (0, 1e-3, "pd"),
        (0, 3e-4, "vic"),
        (0, 3e-4, "pd"),
    ]
    assert all(m.config.td3.lr == m.values["td3.lr"] for m in members)
    assert all(m.config.train.seed == m.seed for m in members)
    groups = sweep.group(members)
    assert len(groups) == 1  # seeds, lr and the (traced) controller vary inside one program
    assert {m.config.env.controller for m in groups[0]} == {"vic", "pd"}
    # a structural key splits the members into programs
    split = sweep.expand(vcfg.load(SMOKE, ['sweep.grid={"env.obs"=["thesis","rich"]}']))
    assert [len(g) for g in sweep.group(split)] == [2, 2]


@pytest.mark.parametrize(
    "sweep_toml, match",
    [
        ('seeds = [0]\ngrid = { "td3.lrr" = [1.0] }', "unknown or unsweepable key 'td3.lrr'"),
        ('seeds = [0]\ngrid = { "td3.lr" = [] }', r"sweep\.grid\.td3\.lr must be a non-empty"),
        ('seeds = [0]\ngrid = { "td3.tau" = ["fast"] }', r"td3\.tau must be a number"),
        ('seeds = [0]\ngrid = { "env.controller" = ["vik"] }', r"env\.controller must be one"),
        ('seeds = [0]\ngrid = { "train.seed" = [1] }', "unknown or unsweepable key"),
        ("seeds = []", r"sweep\.seeds must be a non-empty list"),
        ("seeds = [0]\nbogus = 1", r"unknown key sweep\.bogus"),
    ],
)
def test_bad_sweep_spec_exits_2_naming_it(tmp_path, sweep_toml, match, capsys):
    text = SMOKE.read_text().split("[sweep]")[0] + "[sweep]\n" + sweep_toml + "\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(vcfg.ConfigError, match=match):
        sweep.expand(vcfg.load(path))
    assert sweep.main(["--config", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not (tmp_path / "o").exists()


def test_member_equals_single_run_and_seeds_differ():
    """Member i of the vmapped program equals the same settings trained alone: catches a
    member trained with another member's hyperparameters or key, or the traced controller
    index picking another law than the name."""
    members = sweep.expand(vcfg.load(SMOKE))
    assert len(members) == 4
    (g,) = [sweep.prepare(m) for m in sweep.group(members)]
    progs = sweep.compile_group(g)  # as the sweep compiles it: its program is shared below
    ts = progs.init(g.keys, g.hyper)
    ts, _ = progs.chunk(ts, g.hyper)
    # member 3 (seed 1, pd through the traced index), alone
    i = 3
    m = members[i]
    assert (m.seed, m.values["env.controller"]) == (1, "pd")
    s_hyper = m.config.hyper()
    k_init = runner.run_keys(m.seed)[0]
    # the smoke run's own programs (same spec, compiled ahead of time once per process)
    single = programs.for_run(m.config.spec()).compile(k_init, s_hyper)
    s = single.init(k_init, s_hyper)
    s, _ = single.chunk(s, s_hyper)  # one chunk: warm-up, then 16 updates of each member
    # XLA batches the vmapped matmuls into other kernels than the single run's, so float32
    # sums reassociate (~1e-7 relative). Adam divides each step by sqrt(v): where a gradient
    # component is ~0, that noise can flip its sign and move the weight by up to ~lr in one
    # update (measured here: up to 1.0e-3 = lr after 2 chunks, while the environments' random
    # warm-up and resets agree bitwise). So: equal to within two Adam steps, and 20 times
    # closer to the single run than to the same member with the other seed.
    lr = m.config.td3.lr
    got = jax.tree.map(lambda x: x[i], ts.td3.actor)
    jax.tree.map(
        lambda a, b: np.testing.assert_allclose(a, b, rtol=2e-3, atol=2 * lr), got, s.td3.actor
    )
    other = next(j for j, mm in enumerate(members) if mm.values == m.values and mm.seed != m.seed)
    flat = [
        np.concatenate([np.ravel(x) for x in jax.tree.leaves(t)])
        for t in (got, s.td3.actor, jax.tree.map(lambda x: x[other], ts.td3.actor))
    ]
    assert np.linalg.norm(flat[0] - flat[1]) < np.linalg.norm(flat[0] - flat[2]) / 20
    np.testing.assert_array_equal(ts.iteration[i], s.iteration)
    # different seeds, same controller: clearly different parameters
    by_seed = {mm.seed: j for j, mm in enumerate(members) if mm.values["env.controller"] == "vic"}
    a = jax.tree.leaves(jax.tree.map(lambda x: x[by_seed[0]], ts.td3.actor))[0]
    b = jax.tree.leaves(jax.tree.map(lambda x: x[by_seed[1]], ts.td3.actor))[0]
    assert not np.allclose(a, b)


def test_smoke_sweep_writes_summary_of_every_member(tmp_path, monkeypatch):
    """`python -m vicjax.sweep` writes one summary row and one metrics file per member and
    the learning curves; catches members lost between programs or rows misattributed."""
    out = tmp_path / "sweep"
    assert (
        sweep.main(["--config", str(SMOKE), "--out", str(out), "--set", "train.iterations=10"]) == 0
    )
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert {"seed", "env.controller", "success_rate", "held_rate", "episode_reward"} <= set(rows[0])
    assert {"learning_gain", "eval_best_constant_success_rate"} <= set(rows[0])  # (blank here)
    assert all(0.0 <= float(r["eval_success_rate"]) <= 1.0 for r in rows)
    assert len(list((out / "members").glob("member_*.csv"))) == 4
    assert (out / "learning_curves.png").stat().st_size > 10_000
    # each member's final policy, alone, as a run folder `vicjax.evaluate` judges: the same
    # episodes and the same result as the sweep's own evaluation of that member. Catches a
    # member saved with another member's actor or config (seed), and a policy file that holds
    # more than the actor.
    from vicjax import checkpoint as ckpt
    from vicjax import evaluate

    for i in (1, 2):
        member = out / "members" / f"member_{i:03d}"
        names = set(np.load(member / "checkpoints" / "last.npz").files)
        assert all(n.startswith("tree/td3.actor.") for n in names - {"format", "meta"})
        assert ckpt.read_meta(member / "checkpoints" / "last.npz")["iteration"] == 10
        dest = tmp_path / f"judged_{i}"
        assert evaluate.main([str(member), "--out", str(dest), "--no-baselines"]) == 0
        judged = json.loads((dest / "eval.json").read_text())
        assert judged["episode_reward"] == pytest.approx(float(rows[i]["eval_episode_reward"]))
    # --resume keeps the finished program: nothing is compiled or trained again and the
    # summary is the same; a changed setting is not taken for done. Catches a resume that
    # retrains, drops the kept rows, or reuses rows of another config.
    before = (out / "summary.csv").read_text()

    def no_compile(g):
        raise AssertionError("resume compiled a finished program")

    args = ["--config", str(SMOKE), "--out", str(out), "--set", "train.iterations=10", "--resume"]
    monkeypatch.setattr(sweep, "compile_group", no_compile)
    assert sweep.main(args) == 0
    assert (out / "summary.csv").read_text() == before
    with pytest.raises(AssertionError, match="resume compiled"):
        sweep.main([*args, "--set", "td3.tau=0.0123"])
    # --rejudge judges the saved policies again, without training: each member's own policy
    # on its own episodes gives back the training's evaluation. Catches a rejudge that keeps
    # the stale rows, judges one member's policy (or episodes) for another, or trains.
    for i in range(4):
        path = out / "members" / f"member_{i:03d}.json"
        rec = json.loads(path.read_text())
        rec["rows"][-1].update(eval_episode_reward=1e9, eval_success_rate=-1.0)
        path.write_text(json.dumps(rec))
    assert sweep.main([*args[:-1], "--rejudge"]) == 0
    assert (out / "summary.csv").read_text() == before


def test_sweep_baselines_per_member_on_the_fake_environment():
    """The sweep's final evaluation with baselines, per member: catches members' baselines
    mixed up (member i's learning gain computed from another member's episodes) and rows
    without the baseline columns. On the fake environment (no MuJoCo), whose outcome does not
    depend on the action, so every member's gain is exactly zero."""
    from fakes import FakeEnv

    cfg = vcfg.load(SMOKE, ["train.baselines=true", "train.baseline_grid=2"])
    members = sweep.expand(cfg)
    (g,) = [sweep.prepare(m, env=FakeEnv(cfg.spec().env)) for m in sweep.group(members)]
    rows, comparison, _ = sweep.run_group(g, log=lambda *a: None)
    assert comparison is None  # the thesis's lift: judging.baselines, not the comparison
    assert len(rows) == len(members) == 4
    for r in rows:
        last = r[-1]
        assert last["learning_gain"] == pytest.approx(0.0)
        # the gain in return beside success's: the paired mean is learned - best constant
        assert last["learning_gain_reward"] == pytest.approx(
            last["eval_episode_reward"] - last["eval_best_constant_reward"], abs=1e-3
        )
        assert last["learning_gain_reward_ci95_low"] <= last["learning_gain_reward"]
        assert last["eval_best_constant_success_rate"] == last["eval_success_rate"]
        assert last["eval_random_success_rate"] == last["eval_success_rate"]


def test_program_cut_off_mid_way_goes_on_from_its_partial_checkpoint(tmp_path):
    """A program stopped after its second chunk and run again with its partial checkpoint
    ends with the same rows and the same actors as one run straight through, and the saved
    state is not taken by a program of other settings. Catches a resume that starts again at
    chunk 0 (or skips one), drops the rows before the cut, restores the keys of another chunk
    (the results would differ), or continues from another program's state. On the fake
    environment (no MuJoCo)."""
    from fakes import FakeEnv

    sets = ["train.iterations=12", "train.chunk=4", "train.checkpoint_every=1"]
    cfg = vcfg.load(SMOKE, sets)

    def make(c):
        members = sweep.expand(c)
        return [sweep.prepare(m, env=FakeEnv(c.spec().env)) for m in sweep.group(members)][0]

    g = make(cfg)
    rows_a, _, actor_a = sweep.run_group(g, log=lambda *a: None)

    class Cut(Exception):
        pass

    def stop_after_two(msg):
        if msg.startswith("  chunk 2/"):
            raise Cut

    path = tmp_path / "partial" / "program_000.npz"
    with pytest.raises(Cut):
        sweep.run_group(g, log=stop_after_two, partial=path)
    # the cut came after chunk 2's log line, before its save: the state saved is chunk 1's
    assert ckpt_meta(path)["chunk"] == 0
    said = []
    # with the programs compiled ahead of time, as `python -m vicjax.sweep --resume` runs them
    # (a compiled program cannot be traced for the checkpoint's shapes: the CLI's resume once
    # failed there while the traced one passed)
    compiled = sweep.compile_group(g)
    rows_b, _, actor_b = sweep.run_group(g, log=said.append, partial=path, compiled=compiled)
    assert said[0].startswith("  going on from chunk 2/3")
    assert [len(r) for r in rows_b] == [3] * len(rows_a)
    for ra, rb in zip(rows_a, rows_b, strict=True):
        for a, b in zip(ra, rb, strict=True):
            for k in ("episode_reward", "dist_x", "critic_loss"):
                assert a[k] == pytest.approx(b[k], rel=1e-6, nan_ok=True), k
            assert a["iteration"] == b["iteration"]
            assert np.isfinite(a["critic_loss"])
    for a, b in zip(jax.tree.leaves(actor_a), jax.tree.leaves(actor_b), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
    # another program's settings: its state is not this one's to go on from
    other = make(vcfg.load(SMOKE, [*sets, "td3.tau=0.0123"]))
    assert sweep.load_partial(path, other, other.progs) is None


def ckpt_meta(path):
    from vicjax import checkpoint as ckpt

    return ckpt.read_meta(path)


def test_program_option_runs_that_program_alone_and_resume_does_the_rest(tmp_path, monkeypatch):
    """`--program 2` trains the sweep's second program alone (only its members written), and
    `--resume` then runs the first and keeps the second as it was. Catches a `--program`
    counted from 0 or over the programs left, one that also runs (or drops) the others, and a
    final write that fails or loses members while only some programs are done. On the fake
    environment (no MuJoCo)."""
    from fakes import FakeEnv

    prepare, compile_group = sweep.prepare, sweep.compile_group
    compiled = []

    def fake_prepare(g):
        return prepare(g, env=FakeEnv(g[0].config.spec().env))

    def record(g):
        compiled.append(g.members[0].config.train.checkpoint_every)
        return compile_group(g)

    monkeypatch.setattr(sweep, "prepare", fake_prepare)
    monkeypatch.setattr(sweep, "compile_group", record)
    # two programs that differ in a host setting alone (so they compile to the same code, as
    # the cut-off test's: shared, not compiled again)
    grid = 'sweep.grid={"train.checkpoint_every"=[1, 2]}'
    sets = ["--set", "train.iterations=12", "--set", "train.chunk=4", "--set", grid]
    second = sweep.group(sweep.expand(vcfg.load(SMOKE, sets[1::2])))[1][0]
    second = second.config.train.checkpoint_every
    out = tmp_path / "o"
    args = ["--config", str(SMOKE), "--out", str(out), *sets]
    assert sweep.main([*args, "--program", "2"]) == 0
    assert compiled == [second]
    with open(out / "summary.csv") as f:
        first_rows = list(csv.DictReader(f))
    assert len(first_rows) == 2 and {int(r["train.checkpoint_every"]) for r in first_rows} == {
        second
    }
    assert sweep.main([*args, "--resume"]) == 0
    assert len(compiled) == 2 and compiled[1] != second
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert [r for r in rows if int(r["train.checkpoint_every"]) == second] == first_rows
    # without --resume the chosen program trains again, and the other's rows stay written
    assert sweep.main([*args, "--program", "2"]) == 0
    assert len(compiled) == 3 and compiled[2] == second
    with open(out / "summary.csv") as f:
        assert len(list(csv.DictReader(f))) == 4
    assert sweep.main([*args, "--program", "3"]) == 2
