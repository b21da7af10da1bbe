"""The adapters the peers' trainers run through, each tested through the other library's own
tools, as its users run it:

- `vicjax.gymnax_env` through gymnax's own `reset` / `step` (its auto-reset from its key),
  vmapped over worlds as rejax vmaps it (CI: gymnax is in the dev extra);
- `vicjax.sb3_env` against Stable-Baselines3's own `DummyVecEnv` of single Gymnasium envs
  (only where the `peers` extra is installed: SB3 needs PyTorch, which CI does not carry).

Both on the thesis's lift with 3-step episodes that never arrive (every end a time limit), the
same programs as tests/test_gym.py's where they can share them.
"""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vicjax.gym as vgym

SHORT = dict(episode_steps=3, success_dist=1e-4)


def test_gymnax_step_ends_at_the_limit_resets_from_its_key_and_keeps_the_flags_apart():
    """gymnax's `step`, vmapped over four worlds: `done` at exactly episode_steps, then a
    fresh episode (t = 0, the observation of gymnax's reset); info says truncated, not
    terminated, under the thesis's observation, and carries the mass. The first observation
    is vicjax's own reset's. Catches a step_env that applies no time limit (or its own
    other one), a done that comes a step early or late, and the flags swapped."""
    from vicjax.gymnax_env import GymnaxEnv

    cfg = vgym.settings("Lift-v0", 1, SHORT)
    env = GymnaxEnv.create(cfg.spec().env, cfg.hyper().env)
    params = env.default_params
    assert params.max_steps_in_episode == 3
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    # jitted: vmapped op by op, the two resets compiled about a hundred small programs (20 s)
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    own = jax.jit(jax.vmap(env.ur5.reset_env, in_axes=(0, None)))(keys, params.env)
    np.testing.assert_allclose(np.asarray(obs), np.asarray(own.obs), rtol=0, atol=1e-6)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    act = jnp.zeros((4, 3))
    for t in range(3):
        k = jax.random.split(jax.random.PRNGKey(10 + t), 4)
        obs, state, reward, done, info = step(k, state, act, params)
        assert np.asarray(done).tolist() == [t == 2] * 4, t
    assert np.asarray(info["truncated"]).all() and not np.asarray(info["terminated"]).any()
    assert np.asarray(info["discount"]).tolist() == [1.0] * 4  # a limit: not a terminal state
    assert ((np.asarray(info["mass"]) >= 1.0) & (np.asarray(info["mass"]) <= 4.0)).all()
    assert np.asarray(state.t).tolist() == [0] * 4  # reset by gymnax's step
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(state.obs))
    assert not np.allclose(np.asarray(obs), np.asarray(own.obs))  # a new episode's start


def test_sb3_vec_env_equals_sb3s_dummy_vec_env_of_single_envs():
    """`vicjax.sb3_env.VecEnv` over the native vector env against SB3's DummyVecEnv of single
    envs, seeded the SB3 way, through two auto-resets: observations, rewards, dones and every
    info (the terminal observation, TimeLimit.truncated, the episode's mass). Catches a
    truncation not marked as one (SB3 would not bootstrap through it), a terminal
    observation taken from the next episode, and worlds seeded otherwise than SB3 seeds."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from vicjax.sb3_env import VecEnv

    n = 3
    ours = VecEnv(vgym.VectorEnv(n, "Lift-v0", **SHORT))
    dummy = DummyVecEnv([lambda: gymnasium.make("vicjax/Lift-v0", **SHORT) for _ in range(n)])
    for v in (ours, dummy):
        v.seed(21)
    tol = dict(rtol=1e-4, atol=1e-4)  # float32 rounding of vmapped worlds (tests/test_gym.py)
    np.testing.assert_allclose(ours.reset(), dummy.reset(), **tol)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(7):
        act = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step(act), dummy.step(act)
        np.testing.assert_allclose(o1, o2, **tol)
        np.testing.assert_allclose(r1, r2, **tol)
        assert r1.dtype == r2.dtype and d1.dtype == d2.dtype
        np.testing.assert_array_equal(d1, d2)
        ends += int(d1.all())
        assert [i["TimeLimit.truncated"] for i in i1] == d1.tolist()  # every end a limit
        for a, b in zip(i1, i2, strict=True):
            assert sorted(a) == sorted(b)
            for k in a:
                np.testing.assert_allclose(a[k], b[k], **tol, err_msg=k)
                assert type(a[k]) is type(b[k]), k
    assert ends == 2
