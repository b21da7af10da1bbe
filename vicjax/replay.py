"""Device-resident ring buffer of transitions with uniform sampling (SPEC section 4).

This module owns experience storage for TD3. The buffer is a ``ReplayState`` pytree of
preallocated arrays that lives on the accelerator: adding and sampling are pure, jittable
functions (no host copies), so a whole collect-and-update loop can run inside one ``jit`` or
``lax.scan``. Writes use ``.at[idx].set`` so that XLA can update the buffer in place when the
state is donated. ``replay_add`` and ``replay_sample`` are jitted themselves (a no-op inside an
outer jit) so that eager callers compile each once per shape instead of op by op.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp


class Transition(NamedTuple):
    """One (s, a, r, s', terminated) tuple, or a batch of them along a leading axis.

    ``reward`` and ``terminated`` are scalars per transition; ``terminated`` is float32 0/1 and
    is 1 only for true terminal states (a time-limit truncation is not terminal).
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array


class ReplayState(NamedTuple):
    """``data``: a Transition whose fields have leading dim = capacity; ``pos``: int32 scalar,
    next write index; ``size``: int32 scalar, number of valid (written) slots."""

    data: Transition
    pos: jax.Array
    size: jax.Array


def _capacity(state: ReplayState) -> int:
    return int(jax.tree.leaves(state.data)[0].shape[0])


def replay_init(capacity: int, example: Transition) -> ReplayState:
    """Allocate an empty buffer of ``capacity`` slots shaped and typed like one unbatched
    ``example`` transition (its values are not stored)."""
    capacity = int(capacity)
    if capacity <= 0:
        raise ValueError(f"capacity must be positive, got {capacity}")

    def alloc(x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        return jnp.zeros((capacity, *x.shape), x.dtype)

    return ReplayState(
        data=jax.tree.map(alloc, example),
        pos=jnp.zeros((), jnp.int32),
        size=jnp.zeros((), jnp.int32),
    )


@jax.jit
def replay_add(state: ReplayState, batch: Transition) -> ReplayState:
    """Write a batch of N transitions (leading dim N, static) at slots (pos + arange(N)) %
    capacity, overwriting the oldest ones once full. Raises ValueError (at trace time) if
    N > capacity or a field's per-transition shape does not match the buffer.

    For an in-place update wrap the caller in ``jax.jit(..., donate_argnums=...)`` donating the
    state; the input state must not be used afterwards then."""
    capacity = _capacity(state)
    leaves = jax.tree.leaves(batch)
    n = int(jnp.shape(leaves[0])[0]) if jnp.ndim(leaves[0]) > 0 else 0
    for name, buf, x in zip(Transition._fields, state.data, batch, strict=True):
        if jnp.ndim(x) == 0 or jnp.shape(x)[0] != n:
            raise ValueError(f"batch field {name!r} must have leading dim {n}, got {jnp.shape(x)}")
        if tuple(jnp.shape(x)[1:]) != tuple(buf.shape[1:]):
            raise ValueError(
                f"batch field {name!r} has per-transition shape {jnp.shape(x)[1:]}, "
                f"buffer expects {buf.shape[1:]}"
            )
    if n == 0:
        raise ValueError("cannot add an empty batch")
    if n > capacity:
        # Indices would collide within one scatter, and which write wins is unspecified.
        raise ValueError(f"batch of {n} transitions exceeds replay capacity {capacity}")

    idx = (state.pos + jnp.arange(n, dtype=jnp.int32)) % capacity
    data = jax.tree.map(
        lambda buf, x: buf.at[idx].set(jnp.asarray(x, buf.dtype), unique_indices=True),
        state.data,
        batch,
    )
    return state._replace(
        data=data,
        pos=((state.pos + n) % capacity).astype(jnp.int32),
        size=jnp.minimum(state.size + n, capacity).astype(jnp.int32),
    )


@partial(jax.jit, static_argnames="batch_size")
def replay_sample(state: ReplayState, key: jax.Array, batch_size: int) -> Transition:
    """Draw ``batch_size`` transitions uniformly, with replacement, from the ``size`` written
    slots. ``size`` may be traced. Sampling an empty buffer returns copies of slot 0 (zeros)."""
    # maxval of at least 1 keeps randint well defined before the first write.
    idx = jax.random.randint(key, (int(batch_size),), 0, jnp.maximum(state.size, 1))
    # The indices are in range by construction; "clip" just spares the NaN-fill of the default.
    return jax.tree.map(lambda buf: jnp.take(buf, idx, axis=0, mode="clip"), state.data)
