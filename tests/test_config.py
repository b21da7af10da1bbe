"""Config loading and the one contract between config and the jitted core: types, ranges,
unknown keys, overrides, the resolved TOML round trip, and the roles (static / traced / host)
that decide which settings make a new program."""

import glob
import math
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from vicjax import config as vcfg
from vicjax import env as E
from vicjax import sweep
from vicjax.env import place

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.toml"
SMOKE_SWEEP = ROOT / "experiments" / "smoke_sweep.toml"


def test_every_shipped_config_loads_and_round_trips(tmp_path):
    """Catches a shipped experiment that no longer validates, and a resolved config.toml that
    does not read back as the same config (a field written in the wrong type or lost)."""
    files = sorted(glob.glob(str(ROOT / "experiments" / "**" / "*.toml"), recursive=True))
    assert len(files) >= 15
    for f in files:
        cfg = vcfg.load(f)
        out = tmp_path / "resolved.toml"
        out.write_text(vcfg.to_toml(cfg))
        assert vcfg.load(out) == cfg


def test_thesis_configs_carry_the_thesis_hyperparameters():
    """Catches a thesis config drifting from SPEC section 4's hyperparameters or the thesis's
    control periods and success radii (written out: no per-phase defaults fill them in)."""
    cfg = vcfg.load(ROOT / "experiments" / "thesis" / "lift_vic_1_4kg.toml")
    t = cfg.td3
    assert (t.lr, t.gamma, t.tau, t.policy_delay, t.batch_size) == (3e-5, 0.9, 0.01, 3, 300)
    assert (t.warmup_steps, t.explore_noise, t.target_noise, t.target_noise_clip) == (
        300,
        0.1,
        0.1,
        0.2,
    )
    assert t.buffer_size == 500_000 and cfg.train.iterations == 450 * 50
    assert cfg.env.k_range == (-1200.0, 1200.0) and cfg.env.xi == 10.0
    assert cfg.spec().env.control_dt == 0.2 and cfg.hyper().env.success_dist == 0.035
    approach = vcfg.load(ROOT / "experiments" / "thesis" / "approach_pd_1_2kg.toml")
    assert approach.env.k_range == (-600.0, 600.0) and approach.spec().env.control_dt == 0.5
    assert approach.hyper().env.success_dist == 0.025 and approach.hyper().env.axis_tol == 0.005


def test_overrides_in_toml_syntax():
    """Catches --set values not reaching the traced hyperparameters (controller by index)."""
    cfg = vcfg.load(
        SMOKE, ["env.mass_range=[1.0, 2.0]", 'env.controller="pd"', "td3.lr=1e-4", "train.seed=7"]
    )
    assert cfg.env.mass_range == (1.0, 2.0) and cfg.env.controller == "pd"
    assert cfg.td3.lr == 1e-4 and cfg.train.seed == 7
    h = cfg.hyper()
    assert h.env.mass_high == 2.0 and h.td3.actor_lr == 1e-4 and h.td3.critic_lr == 1e-4
    assert h.env.controller == 2  # dynamics.CONTROLLERS.index("pd")


@pytest.mark.parametrize(
    "override, match",
    [
        ("td3.lrr=1e-3", r"unknown key td3\.lrr"),
        ("bogus.x=1", r"unknown section \[bogus\]"),
        ("td3.batch_size=1.5", r"td3\.batch_size must be an integer"),
        ('td3.lr="fast"', r"td3\.lr must be a number"),
        ("env.mass_range=[2.0, 1.0]", r"env\.mass_range must satisfy"),
        ("env.mass_range=[1.0, 6.0]", r"env\.mass_range must satisfy"),
        ("env.mass_range=[1.0]", r"env\.mass_range must have 2 entries"),
        ("td3.batch_size=5000", r"td3\.batch_size \(5000\) must not exceed td3\.buffer_size"),
        ("td3.gamma=1.0", r"td3\.gamma must lie in \[0, 1\)"),
        ('env.interface="velocity"', r"env\.interface must be one of"),
        ('env.controller="pid"', r"env\.controller must be one of"),
        ("env.control_dt=0.0205", r"env\.control_dt .* whole number of physics steps"),
        ("env.control_dt=0.0", r"env\.control_dt must lie in \(0, 2\]"),
        ("env.num_envs=0", r"env\.num_envs must lie in"),
        ("td3.actor_hidden=[32, 0]", r"td3\.actor_hidden must lie in \[1, 65536\]"),
        ("env.k_range=[10.0, -10.0]", r"env\.k_range must be \[low, high\]"),
        ("env.xi=inf", r"env\.xi must be finite"),
        ("td3.max_grad_norm=0.0", r"td3\.max_grad_norm must lie in \(0, inf\]"),
        ("td3.lr=fast", r"not a TOML value"),
        ("lr=1", r"section\.key"),
    ],
)
def test_bad_values_name_the_field(override, match):
    """Catches a rule that is not checked before compiling, or an error that does not name
    the field and what is allowed."""
    with pytest.raises(vcfg.ConfigError, match=match):
        vcfg.load(SMOKE, [override])


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(vcfg.ConfigError, match="config file not found"):
        vcfg.load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[env\nphase = 1")
    with pytest.raises(vcfg.ConfigError, match="not valid TOML"):
        vcfg.load(bad)


def test_every_field_declares_one_role_and_its_allowed_values():
    """Catches a field added without a role (it would be misfiled by sweeps) or without a
    range or choices (it would reach the program unchecked)."""
    for key, f in vcfg.fields().items():
        m = f.metadata
        assert m["role"] in vcfg.ROLES, key
        # check_mass_range rules the mass range; booleans need no range
        ruled_elsewhere = key in (
            "env.mass_range",
            "td3.reward_norm",
            "env.end_on_success",
            "train.baselines",
        )
        assert m["choices"] is not None or m["lo"] is not None or ruled_elsewhere, key
    assert set(vcfg.keys("static")) | set(vcfg.keys("traced")) | set(vcfg.keys("host")) == set(
        vcfg.fields()
    )


def _other_value(key, v):
    """A different valid value for field `key` (for the role tests)."""
    choices = vcfg.choices(key)
    if choices is not None:
        return next(c for c in choices if c != v)
    if isinstance(v, bool):
        return not v
    if isinstance(v, tuple):
        hi = vcfg.fields()[key].metadata["hi"]
        step = 0.5 if hi is None else min(0.5, (hi - max(v)) / 2)  # inside a bounded range
        return tuple(x + (1 if isinstance(x, int) else step) for x in v)
    if isinstance(v, int):
        return v * 2 if v > 0 else 1
    if math.isinf(v):
        return 10.0
    return {"env.control_dt": 0.04, "env.physics_dt": 0.001}.get(key, v * 0.5 if v else 0.1)


# Settings another value needs to validate (the thesis code's law reads K per cm, symmetric);
# they are traced, so a static field still changes the spec alone through its own value.
_NEEDS = {
    "env.law": {"env.k_range": [-12.0, 12.0], "env.k_fixed": 4.8},
    "env.task": {"env.end_on_success": False},  # the precision lift runs to the limit
}


def _task_of(key: str) -> dict:
    """The settings that make a config of the task that declares [task] setting `key`."""
    owner = next(c for c in E.task_classes() if key.split(".")[1] in c.settings)
    return {"env.phase": owner.phase, "env.task": owner.name,
            "env.end_on_success": not owner.runs_to_time_limit}  # fmt: skip


@pytest.mark.parametrize("key", vcfg.keys("static") + vcfg.keys("traced") + vcfg.keys("host"))
def test_role_decides_spec_hyper_and_program(key):
    """For every field: a static one changes the spec (two values, two programs), a traced
    one changes Hyper only (one program, vmapped), a host one changes neither. Catches a
    static setting that the spec leaves out (the sweep bug: `td3.batch_size` swept but every
    member trained with the first member's value), a traced one that the program never
    receives, and a field whose role is declared but not honoured."""
    base = vcfg.load(SMOKE, ["td3.buffer_size=4096", "td3.max_grad_norm=1.0"])
    if key.startswith("task."):  # a task's own setting: judged on a config of its task
        base = vcfg.with_values(base, _task_of(key))
    other = _other_value(key, vcfg.get(base, key))
    changed = vcfg.with_values(base, {key: other, **_NEEDS.get(key, {})})
    role = vcfg.fields()[key].metadata["role"]
    same_spec = changed.spec() == base.spec()
    same_hyper = changed.hyper() == base.hyper()
    same_program = sweep.program_key(changed) == sweep.program_key(base)
    if role == "static":
        assert not same_spec and not same_program
    elif role == "traced":
        assert same_spec and not same_hyper and same_program
    else:
        assert same_spec and same_hyper
        assert same_program == (key == "train.seed")


def test_sweep_over_batch_size_makes_two_programs_each_with_its_value():
    """The issue's reproducer: a grid over td3.batch_size is two programs, and each member's
    program is built with its own batch size."""
    cfg = vcfg.load(SMOKE_SWEEP, ['sweep.grid={"td3.batch_size"=[16,32]}', "sweep.seeds=[0]"])
    groups = sweep.group(sweep.expand(cfg))
    assert len(groups) == 2
    got = sorted(sweep.prepare(g).progs.spec.batch_size for g in groups)
    assert got == [16, 32]


def test_sweep_groups_by_eval_episodes_and_uses_each_groups_value():
    """Catches train.eval_episodes being part of the key but ignored by the sweep's
    evaluation (it evaluated one round of num_envs episodes whatever was asked)."""
    cfg = vcfg.load(SMOKE_SWEEP, ['sweep.grid={"train.eval_episodes"=[8,24]}', "sweep.seeds=[0]"])
    groups = [sweep.prepare(g) for g in sweep.group(sweep.expand(cfg))]
    assert sorted(g.config.train.eval_episodes for g in groups) == [8, 24]


def test_a_policy_is_judged_on_other_episodes_but_never_under_another_contract():
    """`for_judging` (evaluate --set): the episodes' fields apply and the trained config is
    left alone; a new value of a contract field (observation, controller, interface, law,
    stiffness map), a field of another section, an unknown field and a value out of range are
    refused naming the field. Catches an override dropped, the trained config changed in
    place, and a policy judged on an observation or stiffness map it never saw."""
    trained = vcfg.load(SMOKE)
    judged = vcfg.for_judging(trained, ["env.mass_range=[4.0, 4.0]", 'env.goal="random"'])
    assert judged.env.mass_range == (4.0, 4.0) and judged.env.goal == "random"
    assert trained == vcfg.load(SMOKE)
    assert judged.td3 == trained.td3 and judged.env.obs == trained.env.obs
    # the trained value itself is no change (written as ints or floats alike)
    lo, hi = trained.env.k_range
    assert vcfg.for_judging(trained, [f"env.k_range=[{int(lo)}, {int(hi)}]"]) == trained
    contract = [k for k, f in vcfg.fields().items() if f.metadata["contract"]]
    assert set(contract) == {"env.phase", "env.controller", "env.interface", "env.obs",
                             "env.law", "env.k_range", "env.k_fixed",
                             "env.measure_offset"}  # fmt: skip
    for bad, field in (
        ('env.obs="thesis"', "env.obs"),
        ("env.k_range=[0.0, 8000.0]", "env.k_range"),
        ('env.controller="fixed"', "env.controller"),
        ("env.measure_offset=[0.0, 0.0, 0.056]", "env.measure_offset"),
        ("td3.lr=0.1", "td3.lr"),
        ("env.nope=1", "env.nope"),
        ("env.success_dist=-1.0", "env.success_dist"),
    ):
        with pytest.raises(vcfg.ConfigError, match=field.replace(".", r"\.")):
            vcfg.for_judging(trained, [bad])


def test_derived_values_are_not_written_back():
    """Catches the spec or hyper writing derived values into the user's sections."""
    cfg = vcfg.load(SMOKE)
    spec = cfg.spec()
    hash(spec)  # a jit static argument / dictionary key
    assert cfg.env.control_dt == 0.02 and spec.env.substeps == 10
    assert spec.td3.obs_dim == 13 and spec.td3.max_grad_norm is None
    assert math.isinf(cfg.td3.max_grad_norm)
    assert vcfg.load(SMOKE) == cfg


def test_trainer_never_imports_the_config_module():
    """The contract runs one way: the config builds a TrainSpec for the trainer. Catches the
    trainer reading raw config fields again."""
    code = (
        "import sys, vicjax.trainer, vicjax.env, vicjax.td3\n"
        "assert 'vicjax.config' not in sys.modules, 'trainer imports config'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_a_record_is_read_back_not_compared_as_text():
    """`vcfg.same` (the sweep's --resume and its partial checkpoints): a resolved config
    written before a field existed (the field's line absent) is still the same config while
    cfg holds that field's default; one value changed, or another member's config, is not.
    Catches a resume that retrains every finished program after a field is added (text
    compared) and one that takes another setting's results for done (too loose)."""
    cfg = vcfg.load(ROOT / "experiments" / "smoke_sweep.toml")
    text = vcfg.to_toml(cfg)
    assert vcfg.same(text, cfg)
    older = "\n".join(line for line in text.splitlines() if not line.startswith("preact_cost"))
    assert older != text and vcfg.same(older, cfg)
    assert not vcfg.same(older, vcfg.with_values(cfg, {"td3.preact_cost": 1.0}))
    assert not vcfg.same(text.replace("seed = 0", "seed = 1"), cfg)
    assert not vcfg.same("not toml [", cfg)


def test_the_config_defaults_are_the_environments_own():
    """A default Config builds exactly the environment's own defaults: EnvConfig() and
    EnvParams() with its LawParams() (all but the thesis code's constants, which the config
    derives from the section's k_range, k_fixed, xi, k_ad, m_d and d_max). Catches a default
    written again in EnvSection that drifts from the environment's (a run from a config and
    a test that builds the environment directly would then differ)."""
    cfg = vcfg.Config()
    assert cfg.spec().env == E.EnvConfig()
    got, want = cfg.hyper().env, E.EnvParams()
    for field in want._fields:
        if field == "code":
            continue
        a, b = jax.tree.leaves(getattr(got, field)), jax.tree.leaves(getattr(want, field))
        assert len(a) == len(b) and all(
            np.all(np.asarray(x) == np.asarray(y)) for x, y in zip(a, b, strict=True)
        ), field


def test_a_tasks_settings_are_its_own_section():
    """[task] holds the chosen task's own settings, declared by the task alone (the place
    task's `SETTINGS`): their defaults and ranges come from it, they reach `EnvParams.task`,
    a config of another task refuses them (naming the field and the task), a resolved config
    writes only its own task's, and [env] no longer takes them. Catches a task's setting that
    silently does nothing (set on a task that never reads it), a default or range kept again
    in the config module, a precision record that carries the place task's settings, and an
    override that never reaches the program."""
    placed = vcfg.load(ROOT / "experiments" / "place" / "torque_vic.toml")
    assert placed.hyper().env.task == place.PlaceParams()  # the task's own defaults
    assert set(place.SETTINGS) == set(place.PlaceParams._fields) == set(vcfg.TASK_KEYS)
    for name, st in place.SETTINGS.items():
        m = vcfg.fields()[f"task.{name}"].metadata
        assert (m["role"], m["lo"], m["hi"]) == ("traced", st.lo, st.hi)
    harder = vcfg.with_values(placed, {"task.force_limit": 35.0})
    assert harder.hyper().env.task.force_limit == 35.0 and harder.spec() == placed.spec()
    assert "[task]" in vcfg.to_toml(placed) and "force_limit = 35.0" in vcfg.to_toml(harder)
    precision = vcfg.load(ROOT / "experiments" / "precision_lift" / "torque_vic.toml")
    assert "[task]" not in vcfg.to_toml(precision) and precision.hyper().env.task == ()
    files = {"place": ROOT / "experiments" / "place" / "torque_vic.toml",
             "precision": ROOT / "experiments" / "precision_lift" / "torque_vic.toml"}  # fmt: skip
    for task, bad, match in (
        ("precision", "task.force_limit=30.0", r"task\.force_limit.*'precision'"),
        ("place", "task.force_limit=-1.0", r"task\.force_limit must lie in \[0, 10000\]"),
        ("place", "task.nope=1.0", r"task\.nope"),
        ("place", "env.force_limit=30.0", r"unknown key env\.force_limit"),
    ):
        with pytest.raises(vcfg.ConfigError, match=match):
            vcfg.load(files[task], [bad])
    # a trained place policy may be judged under another force limit, never another contract
    assert vcfg.for_judging(placed, ["task.force_limit=30.0"]).task.force_limit == 30.0
