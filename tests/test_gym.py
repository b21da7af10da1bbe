"""The Gymnasium interface (`vicjax.gym`), tested through Gymnasium's own tools as its users run
it: `gymnasium.make` / `make_vec` by id, `gymnasium.utils.env_checker.check_env`, and
`gymnasium.vector.SyncVectorEnv` of single envs as the reference for the native vector env.

Three programs in all (C MuJoCo, shared through the module's cache): the precision lift's one
world, and the thesis's lift (3-step episodes) as one world and as three.
"""

import dataclasses
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import vicjax.gym as vgym
from vicjax import config as vcfg
from vicjax.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SHORT = dict(episode_steps=3, success_dist=1e-4)  # the lift never arrives: every end a limit


def _lift(**kw):
    return gymnasium.make("vicjax/Lift-v0", **{**SHORT, **kw})


def test_check_env_passes_and_renders_through_the_project_renderer():
    """Gymnasium's checker on the precision lift (spaces, seeding, the step API, render):
    catches observations outside the declared space or of another dtype, a reset(seed) that
    does not repeat, flags that are not bools, and a render that is not an RGB image."""
    from conftest import render_unavailable

    no_render = render_unavailable() is not None
    env = gymnasium.make("vicjax/PrecisionLift-v0", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=no_render)
    if not no_render:
        env.reset(seed=0)
        env.step(np.ones(3, np.float32))
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        assert frame.std() > 5.0  # a scene, not a blank image


def test_the_time_limit_is_a_truncation_unless_the_time_is_observed():
    """The trainer's rule (Environment.limited_step): with the thesis's observation the limit
    truncates; with the time observed (the precision lift's rich_error) it terminates, at
    exactly episode_steps. The mass and held flag come in info at the end, never before.
    Catches a limit reported as a termination (no bootstrap through it), a time-observed
    limit left as a truncation, and an episode ended one step early or late."""
    env = _lift()
    env.reset(seed=1)
    for t in range(3):
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        assert (terminated, truncated) == (False, t == 2), t
        assert bool(info) == (t == 2)
    assert 1.0 <= info["mass"] <= 4.0 and isinstance(info["held"], bool)
    assert info["episode_length"] == 3

    env = gymnasium.make("vicjax/PrecisionLift-v0")
    env.reset(seed=1)
    steps = env.unwrapped.env_config.episode_steps
    for t in range(steps):
        _, _, terminated, truncated, info = env.step(np.ones(3, np.float32))  # K at its top
        assert (terminated, truncated) == (t == steps - 1, False), t
    assert info["held"] is True  # the stiffest spring holds every mass within 1 cm


def test_seeded_reset_repeats_and_the_mass_is_not_observed():
    """reset(seed) repeats exactly and two seeds differ; a 1 kg and a 4 kg cube give the same
    observations from the same seed until the physics tells them apart. Catches a reset that
    ignores its seed (or reuses the last key), and the mass leaking into the observation."""
    env = _lift()
    a, _ = env.reset(seed=7)
    a2, _ = env.reset(seed=7)
    b, _ = env.reset(seed=8)
    np.testing.assert_array_equal(a, a2)
    assert not np.array_equal(a, b)
    light, heavy = _lift(mass_range=(1.0, 1.0)), _lift(mass_range=(4.0, 4.0))
    np.testing.assert_array_equal(light.reset(seed=7)[0], heavy.reset(seed=7)[0])
    act = np.zeros(3, np.float32)
    assert light.step(act)[4] == {} and heavy.step(act)[4] == {}
    for env, mass in ((light, 1.0), (heavy, 4.0)):
        env.step(act)
        *_, info = env.step(act)  # the third step: the limit
        assert info["mass"] == pytest.approx(mass)


def test_the_vector_env_equals_single_envs_in_gymnasiums_sync_vector_env():
    """The native vector env (one call for every world) against Gymnasium's SyncVectorEnv of
    single envs in the same autoreset mode, from the same seed, through two auto-resets:
    observations, rewards, flags and the final observations and infos, entry for entry.
    Catches a world drawn from another seed than Gymnasium's seed + i, an autoreset mode other
    than the one declared (the first observation of the next episode vs the last of this one),
    and final infos laid out or typed otherwise than Gymnasium's. Equal to the contact
    solver's rounding, not to the last bit: XLA batches the vmapped worlds' arithmetic into
    other kernels than one world's, and a contact step amplifies that float32 rounding by a
    CPU-dependent amount (measured at the suite's LLVM -O1, the largest gap over these steps:
    4.6e-6 of the scaled observation on a 2-core Intel Xeon; 2.2e-3 on a 2-core AMD EPYC,
    2026-12-21, in the first steps after an auto-reset, and 0 there at -O3). The mistakes it
    is for part by far more on that AMD CPU: another seed's worlds by at least 0.13 at every
    step, the first observation of the next episode from the last of this one by 0.68. The
    rewards (-100 per metre) part by up to 0.016 there, another seed's by at least 0.11."""
    tol = dict(rtol=0.0, atol=1e-2)
    rew_tol = dict(rtol=0.0, atol=5e-2)
    n = 3
    venv = gymnasium.make_vec(
        "vicjax/Lift-v0", num_envs=n, vectorization_mode="vector_entry_point", **SHORT
    )
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    sync = SyncVectorEnv([_lift for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    o1, _ = venv.reset(seed=11)
    o2, _ = sync.reset(seed=11)
    np.testing.assert_allclose(o1, o2, **tol)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(7):
        act = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
        (ob1, r1, te1, tr1, i1), (ob2, r2, te2, tr2, i2) = venv.step(act), sync.step(act)
        assert ob1.dtype == ob2.dtype and r1.dtype == r2.dtype
        np.testing.assert_allclose(ob1, ob2, **tol)
        np.testing.assert_allclose(r1, r2, **rew_tol)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        assert sorted(i1) == sorted(i2)
        if i1:
            ends += 1
            np.testing.assert_array_equal(i1["_final_obs"], i2["_final_obs"])
            for a, b in zip(i1["final_obs"], i2["final_obs"], strict=True):
                np.testing.assert_allclose(a, b, **tol)
            f1, f2 = i1["final_info"], i2["final_info"]
            assert sorted(f1) == sorted(f2)
            for k in f1:
                assert f1[k].dtype == f2[k].dtype, k
                np.testing.assert_allclose(f1[k], f2[k], **tol, err_msg=k)
    assert ends == 2
    venv.close()
    sync.close()


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: gymnasium.make("vicjax/Lift-v0", stiffnes=1.0), "env.stiffnes"),
        (lambda: gymnasium.make("vicjax/Lift-v0", engine="bullet"), "env.engine"),
        (lambda: gymnasium.make("vicjax/Lift-v0", mass_range=(3.0, 1.0)), "env.mass_range"),
        (lambda: gymnasium.make("vicjax/Approach-v0", xi=-1.0), "env.xi"),
        (lambda: gymnasium.make("vicjax/PrecisionLift-v0", num_envs=4), "env.num_envs"),
        (
            lambda: gymnasium.make_vec(
                "vicjax/Lift-v0",
                num_envs=2,
                vectorization_mode="vector_entry_point",
                control_dt=0.0031,
            ),
            "env.control_dt",
        ),  # fmt: skip
    ],
)
def test_a_bad_keyword_raises_naming_the_field(make, field):
    """Every [env] field is a keyword, checked by the config's own validators before anything
    compiles. Catches keywords passed on unchecked (or silently dropped)."""
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        make()


@pytest.mark.parametrize(
    "env_id, path",
    [
        ("Lift-v0", "experiments/thesis/lift_vic_1_4kg.toml"),
        ("PrecisionLift-v0", "experiments/precision_lift/torque_vic.toml"),
        ("Place-v0", "experiments/place/torque_vic.toml"),
        ("Approach-v0", "experiments/thesis/approach_vic_1_4kg.toml"),
    ],
)
def test_each_id_is_its_experiment_files_environment(env_id, path):
    """The ids' presets against the experiment files they are named after (num_envs and the
    engine apart): catches a preset that drifts from the settings the reports measured."""
    loaded = vcfg.load(ROOT / path)
    want = dataclasses.replace(loaded.env, num_envs=1, engine=vgym.ENGINE)
    assert vgym.settings(env_id, 1, {}).env == want
    assert vgym.settings(env_id, 1, {}).task == loaded.task  # the task's own settings
    env = gymnasium.make(f"vicjax/{env_id}").unwrapped
    assert env.config.env == want and env.env_config.engine == "mujoco"
