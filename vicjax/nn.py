"""Multilayer perceptrons as plain pytrees (SPEC section 4).

This module owns the network parameterisation used by TD3: a network is a tuple of ``Dense``
layers (NamedTuples of arrays), so it can be jitted, vmapped, donated and updated with
``jax.tree`` functions without any framework. It knows nothing about RL or MuJoCo.

Initialisation follows the thesis / TD3 reference code: hidden layers use the PyTorch
``nn.Linear`` default (weights and biases uniform in +-1/sqrt(fan_in)); the last layer is uniform
in +-``final_scale`` (3e-3) so that initial actions and Q-values start near zero instead of
saturating a tanh or dominating the Bellman target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp


class Dense(NamedTuple):
    """One affine layer ``y = x @ w + b``; ``w`` has shape (fan_in, fan_out)."""

    w: jax.Array
    b: jax.Array


def mlp_init(
    key: jax.Array, sizes: Sequence[int], final_scale: float | None = 3e-3
) -> tuple[Dense, ...]:
    """Initialise an MLP with layer widths ``sizes = (in, hidden..., out)``.

    Hidden layers: uniform in +-1/sqrt(fan_in) (PyTorch ``Linear`` default). Last layer: uniform
    in +-``final_scale`` for weights and biases, or the fan-in rule too if ``final_scale`` is None.
    """
    sizes = tuple(int(s) for s in sizes)
    if len(sizes) < 2:
        raise ValueError(f"an MLP needs at least input and output sizes, got {sizes}")
    if any(s <= 0 for s in sizes):
        raise ValueError(f"layer sizes must be positive, got {sizes}")
    final_scale = None if final_scale is None else float(final_scale)
    return _mlp_init_jit(key, sizes, final_scale)


@partial(jax.jit, static_argnums=(1, 2))
def _mlp_init_jit(
    key: jax.Array, sizes: tuple[int, ...], final_scale: float | None
) -> tuple[Dense, ...]:
    # All parameters come from one uniform draw on [-1, 1), sliced per array and scaled by its
    # bound: the key is used exactly once, and one random call compiles several times faster
    # than one per weight and bias (which matters for CPU tests and sweeps that re-init).
    n_layers = len(sizes) - 1
    shapes = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
        shapes += [(fan_in, fan_out), (fan_out,)]
    total = sum(math.prod(shape) for shape in shapes)
    u = jax.random.uniform(key, (total,), jnp.float32, -1.0, 1.0)
    layers = []
    offset = 0
    for i, fan_in in enumerate(sizes[:-1]):
        is_last = i == n_layers - 1
        if is_last and final_scale is not None:
            bound = final_scale
        else:
            bound = 1.0 / float(fan_in) ** 0.5
        arrays = []
        for shape in shapes[2 * i : 2 * i + 2]:
            n = math.prod(shape)
            arrays.append(bound * u[offset : offset + n].reshape(shape))
            offset += n
        layers.append(Dense(w=arrays[0], b=arrays[1]))
    return tuple(layers)


def mlp_apply(
    params: Sequence[Dense],
    x: jax.Array,
    final_activation: Callable[[jax.Array], jax.Array] | None = None,
) -> jax.Array:
    """Apply the MLP to ``x`` of shape (..., in); ReLU between layers, none after the last
    unless ``final_activation`` is given (e.g. ``jnp.tanh`` for a bounded actor)."""
    h = x
    n_layers = len(params)
    for i, layer in enumerate(params):
        # matmul on the last axis keeps any leading batch shape, unbatched input included.
        h = h @ layer.w + layer.b
        if i < n_layers - 1:
            h = jax.nn.relu(h)
    if final_activation is not None:
        h = final_activation(h)
    return h
