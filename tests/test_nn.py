"""Tests for vicjax.nn: shapes, initialisation bounds and seeding.

Inputs are built and checked with NumPy: on CPU every distinct eager jnp op compiles once, and
that, not the arithmetic, would dominate the run time.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax.nn import Dense, mlp_apply, mlp_init

SIZES = (5, 32, 16, 3)
RNG = np.random.default_rng(0)


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_param_structure():
    params = mlp_init(jax.random.key(0), SIZES)
    assert isinstance(params, tuple) and len(params) == len(SIZES) - 1
    for layer, fan_in, fan_out in zip(params, SIZES[:-1], SIZES[1:], strict=True):
        assert isinstance(layer, Dense)
        assert layer.w.shape == (fan_in, fan_out)
        assert layer.b.shape == (fan_out,)
        assert layer.w.dtype == jnp.float32 and layer.b.dtype == jnp.float32


def numpy_mlp(params, x, final=None):
    h = x
    for i, layer in enumerate(params):
        h = h @ np.asarray(layer.w, np.float64) + np.asarray(layer.b, np.float64)
        if i < len(params) - 1:
            h = np.maximum(h, 0.0)
    return h if final is None else final(h)


@pytest.mark.parametrize("lead", [(), (7,), (2, 4)])
def test_output_shapes_and_values(lead):
    params = mlp_init(jax.random.key(0), SIZES, final_scale=None)
    x = RNG.normal(size=(*lead, SIZES[0])).astype(np.float32)
    apply = jax.jit(mlp_apply, static_argnames="final_activation")
    y = np.asarray(apply(params, x))
    assert y.shape == (*lead, SIZES[-1])
    np.testing.assert_allclose(y, numpy_mlp(params, x), rtol=1e-4, atol=1e-5)
    y_tanh = np.asarray(apply(params, x, final_activation=jnp.tanh))
    np.testing.assert_allclose(y_tanh, np.tanh(numpy_mlp(params, x)), rtol=1e-4, atol=1e-5)


def test_init_bounds():
    sizes = (4, 256, 256, 2)
    params = mlp_init(jax.random.key(3), sizes)
    for layer, fan_in in zip(params[:-1], sizes[:-2], strict=True):
        bound = 1.0 / np.sqrt(fan_in)
        for arr in (np.asarray(layer.w), np.asarray(layer.b)):
            assert np.max(np.abs(arr)) <= bound * (1 + 1e-6)  # float32 rounding of the bound
            # uniform over the whole interval, not something narrower
            assert np.max(np.abs(arr)) > 0.8 * bound
            assert abs(np.mean(arr)) < 0.2 * bound
    last_w, last_b = np.asarray(params[-1].w), np.asarray(params[-1].b)
    assert np.max(np.abs(last_w)) <= 3e-3 * (1 + 1e-6)
    assert np.max(np.abs(last_b)) <= 3e-3 * (1 + 1e-6)
    assert np.max(np.abs(last_w)) > 2e-3
    # weights and biases of one layer are not copies of each other
    assert not np.allclose(np.asarray(params[1].w)[0], np.asarray(params[1].b))


def test_final_scale_none_uses_fan_in():
    params = mlp_init(jax.random.key(3), SIZES, final_scale=None)
    bound = 1.0 / np.sqrt(SIZES[-2])
    last_w = np.asarray(params[-1].w)
    assert np.max(np.abs(last_w)) <= bound * (1 + 1e-6)
    assert np.max(np.abs(last_w)) > 0.5 * bound


def test_seeds():
    a = leaves(mlp_init(jax.random.key(0), SIZES))
    b = leaves(mlp_init(jax.random.key(0), SIZES))
    c = leaves(mlp_init(jax.random.key(1), SIZES))
    for la, lb, lc in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(la, lb)
        assert not np.array_equal(la, lc)


def test_init_inside_jit_and_vmap():
    """The init is usable inside jit and vmap (e.g. one network per seed of a sweep)."""
    keys = jax.random.split(jax.random.key(0), 3)
    batched = jax.jit(jax.vmap(lambda k: mlp_init(k, SIZES)))(keys)
    single = mlp_init(keys[1], SIZES)
    for lb, ls in zip(leaves(batched), leaves(single), strict=True):
        np.testing.assert_array_equal(lb[1], ls)


def test_grad_structure():
    params = mlp_init(jax.random.key(0), SIZES)
    x = np.ones((3, SIZES[0]), np.float32)
    grads = jax.jit(jax.grad(lambda p: jnp.sum(mlp_apply(p, x) ** 2)))(params)
    assert jax.tree.structure(grads) == jax.tree.structure(params)
    assert all(np.all(np.isfinite(g)) for g in leaves(grads))


def test_bad_sizes():
    with pytest.raises(ValueError):
        mlp_init(jax.random.key(0), (3,))
    with pytest.raises(ValueError):
        mlp_init(jax.random.key(0), (3, 0, 2))
