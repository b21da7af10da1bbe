"""Adam with bias correction and optional global-norm clipping, written from scratch
(SPEC section 4: no optax).

This module owns the optimiser used by TD3. The interface mirrors the usual ``(init, update)``
pair: ``opt = adam(lr)``, ``state = opt.init(params)``, ``updates, state = opt.update(grads,
state)``, ``params = apply_updates(params, updates)``.

All hyperparameters (``lr``, ``b1``, ``b2``, ``eps``, ``max_grad_norm``) may be JAX tracers, e.g.
when a sweep vmaps over the learning rate, so nothing here branches in Python on their values;
only ``max_grad_norm is None`` (a structural choice) is decided in Python.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

PyTree = Any


class AdamState(NamedTuple):
    """``count``: int32 scalar, number of updates done; ``mu``/``nu``: first and second moment
    estimates, pytrees shaped like the parameters."""

    count: jax.Array
    mu: PyTree
    nu: PyTree


class Optimizer(NamedTuple):
    """``init(params) -> state`` and ``update(grads, state) -> (updates, new_state)``."""

    init: Callable[[PyTree], AdamState]
    update: Callable[[PyTree, AdamState], tuple[PyTree, AdamState]]


def global_norm(tree: PyTree) -> jax.Array:
    """L2 norm of all leaves of ``tree`` taken together, as one float32 scalar."""
    leaves = jax.tree.leaves(tree)
    if not leaves:
        return jnp.zeros((), jnp.float32)
    sq = sum(jnp.sum(jnp.square(jnp.asarray(x, jnp.float32))) for x in leaves)
    return jnp.sqrt(sq)


def clip_by_global_norm(tree: PyTree, max_norm: float | jax.Array) -> PyTree:
    """Scale ``tree`` by min(1, max_norm / ||tree||_2) (global norm over all leaves)."""
    norm = global_norm(tree)
    # jnp.where instead of a Python branch: max_norm may be traced. The maximum() guard keeps
    # the unused branch finite when the norm is 0.
    scale = jnp.where(norm > max_norm, max_norm / jnp.maximum(norm, 1e-30), 1.0)
    return jax.tree.map(lambda g: (g * scale).astype(g.dtype), tree)


def apply_updates(params: PyTree, updates: PyTree) -> PyTree:
    """Return ``params + updates`` leafwise (keeping each parameter's dtype)."""
    return jax.tree.map(lambda p, u: (p + u).astype(p.dtype), params, updates)


def adam(
    lr: float | jax.Array,
    b1: float | jax.Array = 0.9,
    b2: float | jax.Array = 0.999,
    eps: float | jax.Array = 1e-8,
    max_grad_norm: float | jax.Array | None = None,
) -> Optimizer:
    """Adam (Kingma & Ba 2015) with bias correction and optional global-norm clipping.

    With gradient g and step t = count + 1::

        g   <- g * min(1, c / ||g||_2)          (only if max_grad_norm = c is not None;
                                                 ||.||_2 is the global norm over all leaves)
        m_t  = b1 m_{t-1} + (1 - b1) g
        v_t  = b2 v_{t-1} + (1 - b2) g^2
        m^_t = m_t / (1 - b1^t)
        v^_t = v_t / (1 - b2^t)
        Delta = -lr m^_t / (sqrt(v^_t) + eps)

    ``update`` returns Delta (to be added with ``apply_updates``) and the new state.
    """

    def init(params: PyTree) -> AdamState:
        # mu and nu get separate buffers so that a donated state never aliases itself.
        return AdamState(
            count=jnp.zeros((), jnp.int32),
            mu=jax.tree.map(jnp.zeros_like, params),
            nu=jax.tree.map(jnp.zeros_like, params),
        )

    def update(grads: PyTree, state: AdamState) -> tuple[PyTree, AdamState]:
        if max_grad_norm is not None:
            grads = clip_by_global_norm(grads, max_grad_norm)
        count = state.count + jnp.int32(1)
        mu = jax.tree.map(lambda m, g: b1 * m + (1.0 - b1) * g, state.mu, grads)
        nu = jax.tree.map(lambda v, g: b2 * v + (1.0 - b2) * jnp.square(g), state.nu, grads)
        t = count.astype(jnp.float32)
        # 1 - b^t computed as -expm1(t log1p(b - 1)): for b2 = 0.999 the direct form loses
        # about four digits to cancellation in float32 during the first steps.
        bc1 = -jnp.expm1(t * jnp.log1p(jnp.asarray(b1, jnp.float32) - 1.0))
        bc2 = -jnp.expm1(t * jnp.log1p(jnp.asarray(b2, jnp.float32) - 1.0))

        def step(m: jax.Array, v: jax.Array) -> jax.Array:
            m_hat = m / bc1
            v_hat = v / bc2
            return (-lr * m_hat / (jnp.sqrt(v_hat) + eps)).astype(m.dtype)

        updates = jax.tree.map(step, mu, nu)
        new_state = state._replace(
            count=count,
            mu=jax.tree.map(lambda m, g: m.astype(g.dtype), mu, state.mu),
            nu=jax.tree.map(lambda v, g: v.astype(g.dtype), nu, state.nu),
        )
        return updates, new_state

    return Optimizer(init=init, update=update)
