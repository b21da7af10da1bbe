"""The precision lift's comparison (vicjax.compare) on a fake environment whose best constant
and per-mass oracle are known in closed form (tests/fakes.py MassFakeEnv), and its place in a
sweep. No MuJoCo: the comparison's bookkeeping, not the physics."""

import json

import jax
import numpy as np
import pytest
from fakes import MassFakeEnv
from test_sweep import SMOKE

from vicjax import compare, sweep
from vicjax import config as vcfg

LEVELS = 5
T = 10  # smoke_sweep's episode_steps


def z_star(m):
    return (np.asarray(m) - 2.5) / 1.5


@pytest.fixture(scope="module")
def compared():
    cfg = vcfg.load(SMOKE)  # 4 members: seeds [0, 1] x controller [vic, pd]
    (g,) = [
        sweep.prepare(m, env=MassFakeEnv(cfg.spec().env)) for m in sweep.group(sweep.expand(cfg))
    ]
    ts = g.progs.init(g.keys, g.hyper)
    return g, ts, compare.compare(g.progs, ts.td3.actor, g.hyper, g.eval_keys[0], 64, LEVELS)


def test_every_constant_is_evaluated_as_itself_on_the_shared_episodes(compared):
    """The grid is spread over the member slots (25 constants + fixed + random over 4 slots,
    the last round padded): each constant's return must be the closed form for its own
    action on the comparison's episodes. Catches a constant evaluated in another slot's
    place, the padding counted, and episodes that differ between slots."""
    _, _, c = compared
    mass = np.asarray(c["mass_kg"])
    assert c["episodes"] == len(mass) == 64
    for a, got in zip(c["grid"]["actions"], c["grid"]["reward"], strict=True):
        want = np.mean(T * (-np.abs(a[2] - z_star(mass)) - 0.1 * (abs(a[0]) + abs(a[1]))))
        assert got == pytest.approx(want, rel=1e-4, abs=1e-3)
    assert c["fixed"]["reward"] == pytest.approx(np.mean(-T * np.abs(z_star(mass))), rel=1e-4)
    assert c["random"]["reward"] < c["best_constant"]["reward"]


def test_best_constant_and_per_mass_oracle(compared):
    """Best constant over 1-4 kg: a_z = 0 (the median of z*), a_x = a_y = 0; the oracle picks,
    per 0.25 kg bin, the grid's z nearest that bin's z*(m) and is at least as good as any
    single constant, overall and per mass bin. Catches the oracle chosen over all masses,
    by the wrong metric, or the bins misassigned."""
    _, _, c = compared
    actions = np.asarray(c["grid"]["actions"])
    np.testing.assert_allclose(actions[c["best_constant"]["index"]], 0.0, atol=1e-6)
    spacing = 2.0 / (LEVELS - 1)
    for b in c["oracle"]["bins"]:
        a = actions[b["constant"]]
        assert a[0] == a[1] == 0.0
        assert abs(a[2] - z_star(np.mean(b["mass_kg"]))) <= spacing / 2 + 1 / 12 + 1e-6
    assert c["oracle"]["reward"] >= c["best_constant"]["reward"]
    for name, o in c["oracle"]["by_mass"].items():
        assert o["reward"] >= c["best_constant"]["by_mass"][name]["reward"] - 1e-9
    assert c["oracle"]["reward"] > c["best_constant"]["reward"] + 1.0  # the mass matters here


def test_gains_are_paired_per_member(compared):
    """Each member's gain over a baseline is its own return minus the baseline's on the same
    episodes; the learned stiffness per mass bin is the member's own (the fake's frames
    record the action). Catches gains computed against another member's returns."""
    g, ts, c = compared
    assert len(c["members"]) == len(g.members)
    returns = [m["learned"]["reward"] for m in c["members"]]
    assert len(set(np.round(returns, 6))) > 1  # four different untrained actors
    for m in c["members"]:
        for base in ("best_constant", "oracle", "fixed", "random"):
            gain = m["gain"][base]["reward"]["all"]
            assert gain["mean"] == pytest.approx(
                m["learned"]["reward"] - c[base]["reward"], abs=1e-3
            )
            assert gain["ci95"][0] <= gain["mean"] <= gain["ci95"][1]
        assert set(m["stiffness_by_mass_n_per_m"]) == {"1_2kg", "2_3kg", "3_4kg"}


def test_members_must_share_the_environment(compared):
    g, ts, _ = compared
    env = g.hyper.env._replace(mass_high=g.hyper.env.mass_high.at[1].set(3.0))
    with pytest.raises(ValueError, match="member 1 differs in .*mass_high"):
        compare.check_shared_env(g.hyper._replace(env=env), len(g.members))
    compare.check_shared_env(g.hyper, len(g.members))  # controllers differ: allowed


def test_sweep_of_the_precision_lift_writes_the_comparison(tmp_path):
    """A precision-lift sweep with baselines puts every member's gains over the best constant
    and the oracle in its summary row and the seed table names each variant."""
    sets = ['env.task="precision"', "env.end_on_success=false", "train.baselines=true",
            "train.baseline_grid=3"]  # fmt: skip
    cfg = vcfg.load(SMOKE, sets)
    (g,) = [
        sweep.prepare(m, env=MassFakeEnv(cfg.spec().env)) for m in sweep.group(sweep.expand(cfg))
    ]
    rows, comparison, _ = sweep.run_group(g, log=lambda *a: None)
    assert comparison is not None and len(comparison["members"]) == 4
    for r, m in zip(rows, comparison["members"], strict=True):
        assert r[-1]["gain_vs_best_constant"] == m["gain"]["best_constant"]["reward"]["all"]["mean"]
        assert r[-1]["gain_vs_oracle_ci95_low"] <= r[-1]["gain_vs_oracle"]
    comparison["member_values"] = [{"seed": m.seed, **m.values} for m in g.members]
    summary = compare.seed_summary(comparison)
    assert set(summary) == {"env.controller=vic", "env.controller=pd"}
    assert all(s["reward"]["seeds"] == 2 for s in summary.values())
    assert "| env.controller=vic |" in compare.table(comparison)
    jax.clear_caches()


def test_a_schedule_reads_the_time_alone():
    """compare.schedule_act: the action is the row of the episode's segment, whatever else
    the observation holds, and step t of T is in segment t S // T for every step as the env
    writes its fraction (float32 t / T). Catches a schedule that reads the state (the open-loop
    baseline would then be a feedback policy) and segments counted off by one (floor(t / T S)
    in float32 puts 6 of the 50 steps of a 10-segment schedule in the segment before theirs)."""
    act = compare.schedule_act("rich_error", 50)
    assert compare.schedule_act("rich_error", 50) is act  # one program for every schedule
    params = jax.numpy.asarray([[-1.0, -1.0, -1.0], [0.0, 0.5, 1.0], [1.0, 1.0, 1.0]])
    rng = np.random.default_rng(0)
    for frac, row in ((0.0, 0), (0.32, 0), (0.34, 1), (0.66, 1), (0.68, 2), (0.98, 2)):
        for _ in range(3):
            obs = rng.normal(size=16).astype(np.float32) * 5
            obs[12] = frac
            np.testing.assert_array_equal(act(params, obs), params[row])
    steps = 50
    jnp = jax.numpy

    @jax.jit
    def segment_of_each_step(rows):
        frac = jnp.arange(steps).astype(jnp.float32) / steps  # as UR5Env.observe, under jit
        obs = jnp.zeros((steps, 16), jnp.float32).at[:, 12].set(frac)
        return jax.vmap(lambda o: act(rows, o))(obs)[:, 0]

    for segments in (3, 10, 50):
        rows = jnp.arange(segments, dtype=jnp.float32)[:, None] * jnp.ones(3)
        got = np.asarray(segment_of_each_step(rows)).astype(int)
        np.testing.assert_array_equal(got, np.arange(steps) * segments // steps, str(segments))


def test_searched_baselines_choose_on_selection_and_judge_on_test_episodes():
    """compare.searched_baselines on a fake env whose answers are known (TimedMassFakeEnv):
    the searched constant is K = (600, 600, 600) N/m (action 0), the two-segment schedule
    z = +0.5 then -0.5 (K_z 900, 300), each within the search's resolution; no choice scores
    worse on the selection episodes than where it started; the test episodes are other
    episodes than the selection's; a test key equal to the selection's is refused; the per-
    mass oracle follows z*(m) up the mass. Catches a baseline judged on its own selection
    episodes, a schedule that cannot time its stiffness, and a search that ends worse than
    its start."""
    from fakes import TimedMassFakeEnv

    from vicjax import programs
    from vicjax.trainer import make_trainer

    cfg = vcfg.with_values(vcfg.load(SMOKE), {"env.num_envs": 256})
    spec = cfg.spec()
    progs = programs.Programs(make_trainer(spec, env=TimedMassFakeEnv(spec.env)))
    hyper = cfg.hyper()
    sel_eps = compare.Episodes(progs, hyper, jax.random.PRNGKey(1), 512)  # (sample medians to
    test = compare.Episodes(progs, hyper, jax.random.PRNGKey(2), 512)  # ~20 N/m)
    with pytest.raises(ValueError, match="other episodes"):
        compare.searched_baselines(sel_eps, sel_eps, [300.0, 900.0, 300.0], segments=2)
    res = compare.searched_baselines(sel_eps, test, [300.0, 900.0, 300.0], segments=2, bin_kg=1.0,
                                     per_bin=64)  # fmt: skip
    ch = res["chosen"]
    tol = compare.SEARCH_MIN_STEP + 1e-6
    np.testing.assert_allclose(ch["constant"]["stiffness_n_per_m"], [[600.0] * 3], atol=2 * tol)
    want = [[600.0, 600.0, 900.0], [600.0, 600.0, 300.0]]
    np.testing.assert_allclose(ch["schedule"]["stiffness_n_per_m"], want, atol=2 * tol)
    bins = [ch[f"constant_oracle/{b}"] for b in range(3)]
    for c in (ch["constant"], ch["schedule"], *bins):
        assert c["selection_return"] >= c["start_return"]
    assert ch["schedule"]["start_return"] == pytest.approx(ch["constant"]["selection_return"])
    sel_mass = sel_eps.outcomes([[600.0] * 3])["mass"]
    assert not np.array_equal(sel_mass, res["test_mass"])
    # the schedule's timing pays on the test episodes, and the oracle's mass knowledge too
    t = {k: v["reward"].mean() for k, v in res["test"].items()}
    # (1.25 per episode each in expectation; 0 for a schedule blind to time or mass)
    assert t["schedule"] > t["constant"] + 0.8 and t["constant_oracle"] > t["constant"] + 0.8
    kz = [b["stiffness_n_per_m"][0][2] for b in bins]
    assert len(kz) == 3 and kz[0] < kz[1] < kz[2]
    # the oracle in one pass (each episode its bin's choice) is each bin's choice judged
    # alone on those episodes: catches schedules given to the wrong episodes or rounds
    fine = np.searchsorted(res["mass_edges"], res["test_mass"], side="right") - 1
    for b, c in enumerate(bins):
        alone = test.outcomes(c["stiffness_n_per_m"])
        sel = fine == b
        assert sel.any()
        np.testing.assert_array_equal(res["test"]["constant_oracle"]["reward"][sel],
                                      alone["reward"][sel])  # fmt: skip
    # resumed with its choices, nothing is searched again and the verdict is the same
    again = compare.searched_baselines(
        sel_eps, test, [300.0, 900.0, 300.0], segments=2, bin_kg=1.0, per_bin=64, chosen=ch,
        on_choice=lambda c: pytest.fail("searched again"),
    )  # fmt: skip
    for k, v in res["test"].items():
        np.testing.assert_array_equal(again["test"][k]["reward"], v["reward"])
    # stopped mid-search (after the schedule's second batch) and resumed from what was saved
    # (through JSON): the same choices, and no batch searched twice
    saved, seen = [], []

    class Stop(Exception):
        pass

    def stop_in_schedule(c):
        saved.append(json.loads(json.dumps(c)))
        p = c.get(compare.PARTIAL, {})
        if "schedule" in p and p["schedule"]["state"]["batches"] == 2:
            raise Stop

    with pytest.raises(Stop):
        compare.search_choices(sel_eps, [300.0, 900.0, 300.0], 2, 1.0, 64, None,
                               stop_in_schedule, ())  # fmt: skip
    assert set(saved[-1]) == {"constant", compare.PARTIAL}
    resumed = compare.search_choices(sel_eps, [300.0, 900.0, 300.0], 2, 1.0, 64, saved[-1],
                                     seen.append, ())  # fmt: skip
    assert compare.PARTIAL not in resumed and compare.PARTIAL not in seen[-1]
    for k in ("constant", "schedule"):
        a, b = resumed[k], ch[k]
        assert a["stiffness_n_per_m"] == b["stiffness_n_per_m"], k
        assert (a["evals"], a["batches"], a["selection_return"]) == (
            b["evals"], b["batches"], b["selection_return"])  # fmt: skip
    batches = [c[compare.PARTIAL]["schedule"]["state"]["batches"]
               for c in seen if compare.PARTIAL in c]  # fmt: skip
    assert batches and batches[0] == 3  # the resume's first batch is the schedule's third
    # with the pattern move (the searches of a many-segment schedule): the same choices to the
    # search's resolution, each recording how and in which engine it was made. Catches the
    # flag lost on its way down to the compass.
    pat = compare.search_choices(sel_eps, [300.0, 900.0, 300.0], 2, 1.0, 64, None, None, (),
                                 pattern=True)  # fmt: skip
    assert pat["schedule"]["pattern"] and not ch["schedule"]["pattern"]
    np.testing.assert_allclose(pat["schedule"]["stiffness_n_per_m"], want, atol=2 * tol)
    assert pat["schedule"]["engine"] == ch["schedule"]["engine"] == spec.env.engine
    # within a budget of 2 batches a search: each choice says it stopped short and keeps its
    # state; without the budget the searches go on from there to the unbudgeted choices (the
    # schedule, made from the stopped constant, searched again from the constant's new
    # point); a budget no larger leaves them as they are. Catches a budget's lower bound
    # taken for a finished choice, and a schedule kept from a start that has moved.
    cut = compare.search_choices(sel_eps, [300.0, 900.0, 300.0], 2, 1.0, 64, None, None, (),
                                 max_batches=2)  # fmt: skip
    for k in ("constant", "schedule"):
        assert cut[k]["batches"] == 2 and not cut[k]["converged"] and "state" in cut[k], k
        assert ch[k]["converged"] and "state" not in ch[k]
    assert cut["schedule"]["start_n_per_m"] == np.repeat(
        cut["constant"]["stiffness_n_per_m"], 2, 0).tolist()  # fmt: skip
    compare.search_choices(sel_eps, [300.0, 900.0, 300.0], 2, 1.0, 64, cut,
                           lambda c: pytest.fail("searched again"), (), max_batches=2)  # fmt: skip
    went_on = compare.search_choices(sel_eps, [300.0, 900.0, 300.0], 2, 1.0, 64,
                                     json.loads(json.dumps(cut)), None, ())  # fmt: skip
    for k in ("constant", "schedule"):
        a, b = went_on[k], ch[k]
        assert a["stiffness_n_per_m"] == b["stiffness_n_per_m"], k
        assert (a["evals"], a["batches"], a["converged"]) == (b["evals"], b["batches"], True), k
    # one oracle asked for: the other is neither searched nor judged; an unknown one refused
    one = compare.searched_baselines(
        sel_eps, test, [300.0, 900.0, 300.0], segments=2, bin_kg=1.0, per_bin=64,
        chosen={k: v for k, v in ch.items() if not k.startswith("schedule_oracle")},
        on_choice=lambda c: pytest.fail("searched again"), oracles=("constant",),
    )  # fmt: skip
    assert "schedule_oracle" not in one["test"] and "constant_oracle" in one["test"]
    with pytest.raises(ValueError, match="allowed"):
        compare.searched_baselines(sel_eps, test, [300.0] * 3, chosen=ch, oracles=("mass",))


def test_verdict_variant_judges_its_own_members_from_its_own_program(tmp_path):
    """`vicjax.verdict --variant`: in a sweep of several variants, only that variant's members
    (by the sweep's summary.csv) and the best constant of the comparison that trained it.
    Catches a verdict that judges another variant's members (pd's against vic's baselines), or
    starts its searches from another program's grid (comparison_000 for the second program)."""
    from vicjax import verdict

    study, extra = tmp_path / "study", tmp_path / "seeds"
    names = {study: ["a", "b", "a", "b"], extra: ["b", "b"]}
    for folder, variants in names.items():
        for i in range(len(variants)):
            (folder / "members" / f"member_{i:03d}").mkdir(parents=True)
        (folder / "summary.csv").write_text(
            "member,seed,variant\n" + "".join(f"{i},{i},{v}\n" for i, v in enumerate(variants))
        )
    for n, (v, k) in enumerate((("a", 100.0), ("b", 200.0))):
        (study / f"comparison_{n:03d}.json").write_text(json.dumps({
            "member_values": [{"seed": 0, "variant": v}],
            "best_constant": {"stiffness_n_per_m": [k] * 3}}))  # fmt: skip
    dirs = verdict.member_dirs(study, [extra], "b")
    assert [(d.parent.parent.name, d.name) for d in dirs] == [
        ("study", "member_001"), ("study", "member_003"),
        ("seeds", "member_000"), ("seeds", "member_001")]  # fmt: skip
    assert len(verdict.member_dirs(study, [extra])) == 6  # no variant: every member
    assert verdict.study_comparison(study, "b")["best_constant"]["stiffness_n_per_m"][0] == 200.0
    assert verdict.study_comparison(study, None)["best_constant"]["stiffness_n_per_m"][0] == 100.0
    with pytest.raises(SystemExit, match="variant 'c'"):
        verdict.member_dirs(study, [], "c")
    with pytest.raises(SystemExit, match="variant 'c'"):
        verdict.study_comparison(study, "c")


def test_verdict_ladder_and_seed_summary_keep_their_order_and_pairing():
    """vicjax.verdict's arithmetic on outcomes whose answers are known: the ladder's steps are
    (later - earlier) on the same episodes, and the summary's gain over a baseline is the
    member's paired per-episode difference, counted above zero only with its CI. Catches a
    step taken the wrong way round (timing's sign flipped), a gain over the wrong baseline,
    and a seed counted above a baseline it only ties."""
    from vicjax import verdict

    rng = np.random.default_rng(0)
    n = 200
    mass = rng.uniform(1.0, 4.0, n)
    base = rng.normal(200.0, 20.0, n)

    def o(r):
        return {"reward": r, "held": (r > 200.0).astype(float), "success": np.ones(n)}

    tests = {"constant": o(base), "schedule": o(base + 2.0), "schedule_oracle": o(base + 5.0),
             "constant_oracle": o(base + 1.0)}  # fmt: skip
    lad = verdict.ladder(tests)
    assert lad["timing"]["reward"]["mean"] == pytest.approx(2.0)
    assert lad["mass"]["reward"]["mean"] == pytest.approx(3.0)
    assert lad["mass_alone"]["reward"]["mean"] == pytest.approx(1.0)
    members = [{"seed": s, "dir": f"m{s}", "outcomes": o(base + 4.0 + rng.normal(0, 1, n))}
               for s in range(3)]  # fmt: skip
    members.append({"seed": 3, "dir": "m3", "outcomes": o(base + 5.0)})  # ties the oracle
    s = verdict.summary(members, tests, mass)
    g = s["over_seeds"]
    assert g["constant"]["reward"]["mean"] == pytest.approx(4.25, abs=0.3)
    assert g["schedule_oracle"]["reward"]["mean"] == pytest.approx(-0.75, abs=0.3)
    assert g["constant"]["seeds_above"] == 4 and g["schedule_oracle"]["seeds_above"] == 0
    assert [m["seed"] for m in s["members"]] == [0, 1, 2, 3]


def test_verdict_twins_replay_each_seeds_own_profile_open_loop():
    """vicjax.verdict.twins on the fake env whose best z follows the mass and the time: a
    member's K per step on the selection episodes (steps after its episode ended hold
    garbage) becomes its twin (the mean K at each step over the live episodes) and its mass
    twin (that mean per 1 kg bin), each judged open loop on the test episodes; the member here
    plays exactly its mass twin, so its gain over it is 0 and over the twin the paired mean of
    the two. Catches a profile taken over dead steps, episodes given another bin's profile,
    a gain taken the wrong way round, and the seeds of the two judgings mixed up."""
    from fakes import TimedMassFakeEnv

    from vicjax import programs, verdict
    from vicjax.trainer import make_trainer

    cfg = vcfg.with_values(vcfg.load(SMOKE), {"env.num_envs": 256})
    spec = cfg.spec()
    progs = programs.Programs(make_trainer(spec, env=TimedMassFakeEnv(spec.env)))
    sel = compare.Episodes(progs, cfg.hyper(), jax.random.PRNGKey(1), 256)
    test = compare.Episodes(progs, cfg.hyper(), jax.random.PRNGKey(2), 256)
    sel_mass = sel.outcomes([[600.0] * 3])["mass"]
    steps = spec.env.episode_steps
    t = np.arange(steps)
    k = np.full((256, steps, 3), 600.0)
    k[..., 2] = 600.0 + 300.0 * (
        (sel_mass[:, None] - 2.5) / 1.5 + np.where(t < steps // 2, 0.5, -0.5)
    )
    live = np.ones((256, steps), bool)
    live[::2, steps - 3 :] = False  # half the episodes end early: what follows is not theirs
    k[::2, steps - 3 :] = 1e4
    edges = compare.oracle_edges(test, verdict.TWIN_BIN_KG)
    fine_sel = compare.bin_of(sel_mass, edges)

    def mean_live(mask):
        w = live[mask][..., None]
        return (k[mask] * w).sum(0) / w.sum(0)

    prof = mean_live(np.ones(256, bool))
    by_bin = np.stack([mean_live(fine_sel == b) for b in range(len(edges) - 1)])
    assert prof.max() < 1200.0  # the dead steps' 1e4 left out
    mass = test.outcomes([[600.0] * 3])["mass"]
    twin_ref = test.outcomes(prof)
    mass_ref = test.outcomes_each(by_bin[compare.bin_of(mass, edges)])
    on_sel = [{"seed": 3, "outcomes": {"k_step": k, "live": live, "mass": sel_mass}}]
    members = [{"seed": 3, "outcomes": {x: mass_ref[x] for x in ("reward", "held", "mass")}}]
    table, outs = verdict.twins(on_sel, members, test, mass)
    np.testing.assert_allclose(outs["seed3.twin"]["reward"], twin_ref["reward"], rtol=1e-6)
    np.testing.assert_allclose(outs["seed3.mass_twin"]["reward"], mass_ref["reward"], rtol=1e-6)
    g = table["members"][0]["gain"]
    assert g["mass_twin"]["reward"]["mean"] == pytest.approx(0.0, abs=1e-4)
    want = float(np.mean(mass_ref["reward"] - twin_ref["reward"]))
    assert want > 0.1 and g["twin"]["reward"]["mean"] == pytest.approx(want, rel=1e-4)
    np.testing.assert_allclose(table["members"][0]["profile_n_per_m"], prof)
    assert "| 3 |" in verdict.twins_markdown(table)
    with pytest.raises(ValueError, match="differ"):
        verdict.twins(on_sel, [{**members[0], "seed": 4}], test, mass)


def test_verdict_peak_force_by_mass_bins_each_baseline_and_seed():
    """The verdict's peak contact push against the mass (the place task's landing): per 1 kg
    bin of the test episodes, each baseline's and each seed's mean and 90th percentile.
    Catches episodes put in the neighbouring bin, a seed given a baseline's pushes, and the
    table left out of the report where a task has contact. And a choice its search's budget
    stopped is named in the report as a lower bound (a finished one is not): catches a
    budget's schedule reported as the best one."""
    from vicjax import verdict

    rng = np.random.default_rng(2)
    mass = rng.uniform(1.0, 4.0, 600)
    tests = {"constant": {"peak_force": 10.0 * mass}, "schedule": {"peak_force": 0.0 * mass}}
    members = [{"seed": 7, "outcomes": {"peak_force": 100.0 + 0.0 * mass}}]
    d = verdict.peak_force_by_mass(members, tests, mass)
    assert d["mass_kg"] == [[1.0, 2.0], [2.0, 3.0], [3.0, 4.0]]
    for b, (lo, hi) in enumerate(d["mass_kg"]):
        sel = (mass >= lo) & (mass < hi)
        cell = d["baselines"]["constant"][b]
        assert cell["mean"] == pytest.approx(10.0 * mass[sel].mean())
        assert cell["p90"] == pytest.approx(np.percentile(10.0 * mass[sel], 90))
        assert d["seeds"]["7"][b] == {"mean": 100.0, "p90": 100.0}
        assert d["baselines"]["schedule"][b]["p90"] == 0.0
    res = {"test_episodes": 600, "selection_episodes": 1, "per_bin_episodes": 1, "bin_kg": 1.0,
           "summary": {"members": [], "learned": {k: {"mean": 0.0, "ci95": [0.0, 0.0]}
                                                  for k in ("reward", "held")}},
           "baselines": {}, "ladder": {}, "stiffness": {}, "peak_force_by_mass": d}  # fmt: skip
    assert "| seed 7 | 100.0 / 100.0 | 100.0 / 100.0 | 100.0 / 100.0 |" in verdict.markdown(res)
    zero = [{"mean": 0.0, "p90": 0.0}] * 3  # a task without contact: no table
    quiet = {**d, "baselines": {"constant": zero}, "seeds": {"7": zero}}
    assert "Peak contact" not in verdict.markdown({**res, "peak_force_by_mass": quiet})
    assert "lower bound" not in verdict.markdown(res)
    chosen = {"constant": {"converged": True, "batches": 9},
              "schedule": {"converged": False, "batches": 23, "evals": 1131,
                           "state": {"step": [250.0, 125.0]}}}  # fmt: skip
    md = verdict.markdown({**res, "chosen": chosen})
    assert "The schedule search stopped at its budget" in md and "step still 250 N/m" in md
    assert "constant search stopped" not in md


def test_verdict_stiffness_by_mass_bins_each_seed_and_the_oracles(tmp_path):
    """The verdict's learned-K-against-mass table: each seed's mean K per oracle bin from its
    episodes' mean K, the constant oracle's K and the schedule oracle's mean over its segments.
    Catches episodes put in the neighbouring bin, seeds pooled into one line, a schedule read
    by its first segment instead of its time mean, and steps after an episode's end counted in
    its mean K; and a figure that cannot be drawn without the oracles."""
    from types import SimpleNamespace

    from vicjax import plots, verdict

    rng = np.random.default_rng(1)
    mass = rng.uniform(1.0, 3.0, 300)
    edges = [1.0, 2.0, 3.0]
    members = [{"seed": s, "outcomes": {"k_mean": np.stack([100.0 * s + 1000.0 * mass] * 3, 1)}}
               for s in (5, 6)]  # fmt: skip
    chosen = {"constant_oracle/0": {"stiffness_n_per_m": [[1.0, 2.0, 3.0]]},
              "constant_oracle/1": {"stiffness_n_per_m": [[4.0, 5.0, 6.0]]},
              "schedule_oracle/0": {"stiffness_n_per_m": [[0.0] * 3, [2.0, 4.0, 6.0]]},
              "schedule_oracle/1": {"stiffness_n_per_m": [[8.0] * 3, [8.0] * 3]}}  # fmt: skip
    d = verdict.stiffness_by_mass(members, chosen, mass, edges)
    assert d["mass_kg"] == [[1.0, 2.0], [2.0, 3.0]]
    for s in (5, 6):
        for b, (lo, hi) in enumerate(d["mass_kg"]):
            sel = (mass >= lo) & (mass < hi)
            want = 100.0 * s + 1000.0 * mass[sel].mean()
            np.testing.assert_allclose(d["seeds"][str(s)][b], [want] * 3)
    assert d["constant_oracle"] == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    assert d["schedule_oracle"] == [[1.0, 2.0, 3.0], [8.0, 8.0, 8.0]]
    assert plots.verdict_stiffness(d, tmp_path / "k.png").stat().st_size > 0
    # judged without oracles (`--oracles` and none): the table and the figure have the seeds
    # alone; catches a figure that needs the constant oracle and dies after the judging
    bare = verdict.stiffness_by_mass(members, {}, mass, edges)
    assert "constant_oracle" not in bare and "schedule_oracle" not in bare
    assert plots.verdict_stiffness(bare, tmp_path / "bare.png").stat().st_size > 0

    # mean_stiffness: episode 0 lives 2 of 3 steps, episode 1 all 3
    k = np.array([[[10.0] * 3, [1.0] * 3], [[20.0] * 3, [2.0] * 3], [[900.0] * 3, [3.0] * 3]])
    live = np.array([[1, 1], [1, 1], [0, 1]], bool)
    ev = SimpleNamespace(live=live, frames=SimpleNamespace(stiffness=k))
    np.testing.assert_allclose(compare.mean_stiffness([ev, ev], 3), [[15.0] * 3, [2.0] * 3,
                                                                      [15.0] * 3])  # fmt: skip


def test_batched_scores_are_each_schedule_judged_alone():
    """Episodes.scores plays P schedules in one vmapped call per round: each score must be
    that schedule's mean return judged alone on the same episodes, whatever the padding.
    Catches the batch's schedules given to the wrong slots, the padding counted as a
    candidate, and the P copies drawing other episodes than one schedule's."""
    from fakes import TimedMassFakeEnv

    from vicjax import programs
    from vicjax.trainer import make_trainer

    cfg = vcfg.with_values(vcfg.load(SMOKE), {"env.num_envs": 64})
    spec = cfg.spec()
    progs = programs.Programs(make_trainer(spec, env=TimedMassFakeEnv(spec.env)))
    eps = compare.Episodes(progs, cfg.hyper(), jax.random.PRNGKey(3), 100)  # 2 rounds
    ks = np.array([[[600.0] * 3, [600.0, 600.0, 300.0]], [[100.0] * 3, [900.0] * 3],
                   [[600.0, 600.0, 900.0], [600.0, 600.0, 300.0]]])  # fmt: skip
    alone = [eps.outcomes(k)["reward"].mean() for k in ks]
    assert len(set(np.round(alone, 6))) == 3  # the three differ, so a swap would show
    for width in (None, 5):
        np.testing.assert_allclose(eps.scores(ks, width), alone, rtol=1e-6)


def test_searched_stiffness_box_and_actions_follow_the_law():
    """A search's box and its N/m-to-action map are the law's: the text law's affine map over
    its N/m range, the thesis code's K = k_high a per cm, and with env.code_k_range = "free"
    the code law's [low, high] per cm. Catches the code law's per-cm range read as N/m (a
    search boxed into [0, 60] N/m), the text law's map applied to it, and the free range's
    floor ignored (its a = 0 read as K = 0)."""
    from types import SimpleNamespace

    from vicjax import dynamics as dyn

    def eps(path):
        cfg = vcfg.load(path)
        progs = SimpleNamespace(spec=SimpleNamespace(env=SimpleNamespace(law=cfg.env.law)))
        return compare.Episodes(progs, cfg.hyper(), jax.random.PRNGKey(0), 1), cfg

    code, cfg = eps("experiments/precision_lift/code_vic.toml")
    assert cfg.env.law == "thesis_code"
    hi = cfg.env.k_range[1] * dyn.CM_PER_M
    assert code.k_box() == (0.0, hi)
    np.testing.assert_allclose(code._actions([[0.0, hi / 2, hi]]), [[0.0, 0.5, 1.0]])
    assert compare._lowest_action(code.progs.spec, code.hyper) == 0.0  # the grid from K = 0
    text, cfg = eps("experiments/precision_lift/torque_vic.toml")
    lo, hi = cfg.env.k_range
    assert text.k_box() == (max(lo, 0.0), hi)
    np.testing.assert_allclose(text._actions([[lo, hi]]), [[-1.0, 1.0]])
    # the untried fix's range, [0, 60] per cm: a = -1 is K = 0, and the grid starts there
    free = vcfg.with_values(vcfg.load("experiments/precision_lift/code_vic.toml"),
                            {"env.code_k_range": "free", "env.k_range": (0.0, 60.0)})  # fmt: skip
    progs = SimpleNamespace(spec=SimpleNamespace(env=SimpleNamespace(law="thesis_code")))
    fe = compare.Episodes(progs, free.hyper(), jax.random.PRNGKey(0), 1)
    assert fe.k_box() == (0.0, 6000.0)
    np.testing.assert_allclose(fe._actions([[0.0, 3000.0, 6000.0]]), [[-1.0, 0.0, 1.0]])
    assert compare._lowest_action(progs.spec, fe.hyper) == -1.0
    np.testing.assert_allclose(
        compare._stiffness(progs.spec, fe.hyper, [[-1.0, 0.0, 1.0]]), [[0.0, 3000.0, 6000.0]]
    )
