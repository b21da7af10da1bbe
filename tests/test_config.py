"""Config loading: types, ranges, unknown keys, overrides, and the resolved TOML round trip."""

import glob
from pathlib import Path

import pytest

from vicjax import config as vcfg

ROOT = Path(__file__).resolve().parents[1]


def test_every_shipped_config_loads_and_round_trips(tmp_path):
    files = sorted(glob.glob(str(ROOT / "experiments" / "**" / "*.toml"), recursive=True))
    assert len(files) >= 15
    for f in files:
        cfg = vcfg.load(f)
        out = tmp_path / "resolved.toml"
        out.write_text(vcfg.to_toml(cfg))
        assert vcfg.load(out) == cfg


def test_thesis_configs_carry_the_thesis_hyperparameters():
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
    assert cfg.env_config().period == 0.2
    approach = vcfg.load(ROOT / "experiments" / "thesis" / "approach_pd_1_2kg.toml")
    assert approach.env.k_range == (-600.0, 600.0) and approach.env_config().period == 0.5
    assert approach.env_params().success_dist == 0.025


def test_overrides_in_toml_syntax():
    cfg = vcfg.load(
        ROOT / "experiments" / "smoke.toml",
        ["env.mass_range=[1.0, 2.0]", 'env.controller="pd"', "td3.lr=1e-4", "train.seed=7"],
    )
    assert cfg.env.mass_range == (1.0, 2.0) and cfg.env.controller == "pd"
    assert cfg.td3.lr == 1e-4 and cfg.train.seed == 7
    assert cfg.env_params().mass_high == 2.0 and cfg.td3_hparams().actor_lr == 1e-4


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
        ("env.control_dt=0.0205", r"env\.control_dt .* whole number of physics steps"),
        ("env.num_envs=0", r"env\.num_envs must lie in"),
        ("td3.lr=fast", r"not a TOML value"),
        ("lr=1", r"section\.key"),
    ],
)
def test_bad_values_name_the_field(override, match):
    with pytest.raises(vcfg.ConfigError, match=match):
        vcfg.load(ROOT / "experiments" / "smoke.toml", [override])


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(vcfg.ConfigError, match="config file not found"):
        vcfg.load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[env\nphase = 1")
    with pytest.raises(vcfg.ConfigError, match="not valid TOML"):
        vcfg.load(bad)


def test_static_and_traced_split():
    cfg = vcfg.load(ROOT / "experiments" / "smoke.toml")
    env_cfg = cfg.env_config()
    hash(env_cfg)  # static: hashable, a jit static argument
    hash(cfg.td3_config())
    params = cfg.env_params()
    assert params.law.k_high == 1200.0 and params.mass_low == 1.0
    # derived values are computed, not written back into the user's sections
    assert cfg.env.control_dt == 0.02 and env_cfg.substeps == 10
    assert cfg.env.success_dist == 0.0 and params.success_dist == 0.035
