"""Tests for vicjax.replay: ring-buffer wrap-around, sampling support, jit.

Batches are built with NumPy: on CPU every distinct eager jnp op compiles once.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax.replay import ReplayState, Transition, replay_add, replay_init, replay_sample

OBS_DIM, ACT_DIM = 3, 2


def example():
    return Transition(
        obs=np.zeros(OBS_DIM, np.float32),
        action=np.zeros(ACT_DIM, np.float32),
        reward=np.zeros((), np.float32),
        next_obs=np.zeros(OBS_DIM, np.float32),
        terminated=np.zeros((), np.float32),
    )


def make_batch(ids, xp=np):
    """Transitions whose every field encodes its id, so slots can be identified."""
    ids = xp.asarray(ids, xp.float32)
    return Transition(
        obs=xp.repeat(ids[:, None], OBS_DIM, axis=1),
        action=xp.repeat(-ids[:, None], ACT_DIM, axis=1),
        reward=ids * 10.0,
        next_obs=xp.repeat(ids[:, None] + 0.5, OBS_DIM, axis=1),
        terminated=(ids % 2).astype(xp.float32),
    )


def test_init_shapes():
    state = replay_init(7, example())
    assert isinstance(state, ReplayState)
    assert state.data.obs.shape == (7, OBS_DIM)
    assert state.data.action.shape == (7, ACT_DIM)
    assert state.data.reward.shape == (7,)
    assert state.data.terminated.shape == (7,)
    assert state.pos.dtype == jnp.int32 and state.size.dtype == jnp.int32
    assert int(state.pos) == 0 and int(state.size) == 0
    assert state.data.obs.dtype == jnp.float32
    assert not np.any(np.asarray(state.data.obs))


def test_wraps_around():
    capacity = 10
    state = replay_init(capacity, example())
    add = jax.jit(replay_add, donate_argnums=0)
    written = []
    next_id = 1
    for n in (3, 4, 3, 3):  # 13 = capacity + 3 transitions, none of the sizes divides 10
        ids = list(range(next_id, next_id + n))
        next_id += n
        state = add(state, make_batch(ids))
        written += ids
        assert int(state.pos) == len(written) % capacity
        assert int(state.size) == min(len(written), capacity)

    # slot i holds the newest transition written to it: id (number written - 1) mod capacity
    expected = np.zeros(capacity)
    for k, transition_id in enumerate(written):
        expected[k % capacity] = transition_id
    np.testing.assert_array_equal(state.data.obs[:, 0], expected)
    np.testing.assert_array_equal(state.data.reward, expected * 10.0)
    np.testing.assert_array_equal(state.data.action[:, 1], -expected)
    np.testing.assert_array_equal(state.data.next_obs[:, 2], expected + 0.5)
    np.testing.assert_array_equal(state.data.terminated, expected % 2)
    # ids 11..13 overwrote slots 0..2, ids 4..10 survive in slots 3..9
    np.testing.assert_array_equal(expected, [11, 12, 13, 4, 5, 6, 7, 8, 9, 10])


def test_add_full_capacity_batch_and_too_large():
    state = replay_init(4, example())
    state = replay_add(state, make_batch([1, 2, 3]))
    state = replay_add(state, make_batch([4, 5, 6, 7]))  # N == capacity, starting mid-buffer
    np.testing.assert_array_equal(state.data.obs[:, 0], [5, 6, 7, 4])
    assert int(state.pos) == 3 and int(state.size) == 4
    with pytest.raises(ValueError):
        replay_add(state, make_batch([1, 2, 3, 4, 5]))
    with pytest.raises(ValueError):
        jax.jit(replay_add)(state, make_batch([1, 2, 3, 4, 5]))


def test_shape_mismatch_raises():
    state = replay_init(4, example())
    bad = make_batch([1, 2])._replace(obs=jnp.zeros((2, OBS_DIM + 1)))
    with pytest.raises(ValueError):
        replay_add(state, bad)


def test_does_not_mutate_input():
    state = replay_init(5, example())
    before = np.asarray(state.data.obs).copy()
    new = replay_add(state, make_batch([1, 2]))
    np.testing.assert_array_equal(state.data.obs, before)
    assert int(state.pos) == 0 and int(new.pos) == 2


def test_samples_only_written_slots():
    state = replay_init(100, example())
    state = replay_add(state, make_batch([1, 2, 3, 4, 5]))
    batch = replay_sample(state, jax.random.key(0), batch_size=10_000)
    assert batch.obs.shape == (10_000, OBS_DIM)
    assert batch.reward.shape == (10_000,)
    ids = np.asarray(batch.obs[:, 0])
    assert set(np.unique(ids).tolist()) == {1.0, 2.0, 3.0, 4.0, 5.0}
    # the fields of one sampled row come from one transition
    np.testing.assert_array_equal(np.asarray(batch.reward), ids * 10.0)
    np.testing.assert_array_equal(np.asarray(batch.next_obs[:, 0]), ids + 0.5)
    # roughly uniform: each of 5 ids expected 2000 times (std ~ 40)
    counts = np.bincount(ids.astype(int), minlength=6)[1:]
    assert np.all(np.abs(counts - 2000) < 250)


def test_sample_keys_differ():
    # same shapes as test_samples_only_written_slots, so replay_sample compiles once for both
    state = replay_init(100, example())
    state = replay_add(state, make_batch(np.arange(1, 101)))
    assert int(state.size) == 100 and int(state.pos) == 0
    a = replay_sample(state, jax.random.key(1), batch_size=10_000)
    b = replay_sample(state, jax.random.key(2), batch_size=10_000)
    c = replay_sample(state, jax.random.key(1), batch_size=10_000)
    assert not np.array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.obs, c.obs)
    # a full buffer is sampled over all its slots
    assert np.unique(np.asarray(a.obs[:, 0])).size == 100


def test_jit_add_sample_in_scan():
    state = replay_init(16, example())

    def body(carry, i):
        st, key = carry
        key, k_sample = jax.random.split(key)
        ids = jnp.stack([i * 3 + 1.0, i * 3 + 2.0, i * 3 + 3.0])
        st = replay_add(st, make_batch(ids, xp=jnp))
        batch = replay_sample(st, k_sample, 8)
        return (st, key), jnp.max(batch.obs[:, 0])

    (state, _), maxima = jax.jit(
        lambda s: jax.lax.scan(body, (s, jax.random.key(0)), jnp.arange(10))
    )(state)
    assert int(state.size) == 16 and int(state.pos) == 30 % 16
    # never samples beyond what had been written by that iteration
    assert np.all(np.asarray(maxima) <= 3 * np.arange(1, 11))
