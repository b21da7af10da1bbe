"""Running the programs: the one chunk loop and the greedy evaluation in rounds.

Owns `chunks` (the one chunk loop: a host loop between jitted `lax.scan` chunks, which logs,
checkpoints and evaluates), the evaluation policies (`policy`: learned, constant, random,
exploring; `policy_rounds` for a policy function of another library), and the rounds of
evaluation episodes, summed or per episode (`rounds`, `episodes`, `summed`, `evaluate`): the
same key gives every policy the same episodes. Whatever comes back to the host comes through
`vicjax.distributed.host`, so every process holds the whole result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import distributed
from vicjax.programs import Programs
from vicjax.trainer import (
    ChunkStats,
    EpisodeSums,
    Hyper,
    Policy,
    TrainSpec,
    TrainState,
)


class Chunk(NamedTuple):
    index: int
    state: TrainState
    stats: ChunkStats
    seconds: float  # this chunk's wall time (the first includes compilation unless AOT)


def chunks(progs: Programs, ts: TrainState, hyper: Hyper, start: int, stop: int) -> Iterator[Chunk]:
    """The one chunk loop: runs chunks start..stop-1 and yields each when its statistics are
    on the host (the caller logs, checkpoints and evaluates between chunks)."""
    for c in range(start, stop):
        distributed.sync("chunk")  # its collectives wait only 30 s for a process that lags
        t0 = time.perf_counter()
        ts, stats = progs.chunk(ts, hyper)
        stats = distributed.host(stats)
        yield Chunk(c, ts, stats, time.perf_counter() - t0)


def n_chunks(spec: TrainSpec, iterations: int) -> int:
    return math.ceil(iterations / spec.chunk)


def policy(progs: Programs, kind: int, action=None, members: int | None = None) -> Policy:
    """An evaluation Policy for these programs (stacked per member for a sweep)."""
    p = Policy.of(kind, action, progs.spec.td3.act_dim)
    if progs.members:
        p = jax.tree.map(lambda x: jnp.broadcast_to(x, (members, *x.shape)), p)
    return p


def policy_rounds(
    progs: Programs, act, params, hyper: Hyper, key, n: int, per_round=False, batched=False
):
    """`rounds` for another policy, `act(params, obs) -> action` (one run's programs): the same
    episodes as `rounds` gives vicjax's own policies for the same key. per_round=True: `params`
    is a sequence, round r's parameters its r-th (a policy that differs per episode).
    batched=True: `params` has a leading axis of P policies, which play every round's same
    episodes in one call (`Programs.policy_program(batched=True)`); each round's evaluation
    then has that leading axis."""
    fn = progs.policy_program(act, batched=batched)
    keys = jax.random.split(key, math.ceil(n / progs.spec.num_envs))
    if per_round and len(params) != len(keys):
        raise ValueError(f"{len(params)} rounds of parameters for {len(keys)} rounds")
    out = []
    for r, k in enumerate(keys):
        distributed.sync("evaluate")
        out.append(distributed.host(fn(params[r] if per_round else params, k, hyper)))
    return out


def rounds(progs: Programs, actor, hyper: Hyper, key, n: int, pol: Policy | None = None):
    """`pol`'s evaluations (default the learned greedy policy) from fresh resets, in rounds of
    num_envs until at least `n` episodes are counted, each on the host; the same key gives
    every policy the same episodes. For a sweep, `key` is one key per member."""
    count = math.ceil(n / progs.spec.num_envs)
    key = distributed.host(key)  # split here (keys are small), placed with the programs' sharding
    if progs.members:
        keys = jax.vmap(lambda k: jax.random.split(k, count), out_axes=1)(key)
        members = key.shape[0]
    else:
        keys = jax.random.split(key, count)
        members = None
    if pol is None:
        pol = policy(progs, Policy.LEARNED, members=members)
    actor, hyper, pol = progs.put((actor, hyper, pol))
    out = []
    for k in keys:
        distributed.sync("evaluate")
        out.append(distributed.host(progs.evaluate(actor, progs.put(k), hyper, pol)))
    return out


def episodes(progs: Programs, actor, hyper: Hyper, key, n: int, pol: Policy | None = None):
    """(EpisodeSums, each episode's end metrics) of `rounds`: the end metrics are
    concatenated along the episode axis (after the member axis of a sweep)."""
    return summed(progs, rounds(progs, actor, hyper, key, n, pol))


def summed(progs: Programs, evs) -> tuple:
    """(EpisodeSums, end metrics) of evaluation rounds (`rounds`), as `episodes` returns."""
    total = jax.tree.map(lambda *xs: sum(xs[1:], xs[0]), *[ev.sums for ev in evs])
    axis = 1 if progs.members else 0
    return total, jax.tree.map(lambda *xs: np.concatenate(xs, axis=axis), *[ev.end for ev in evs])


def evaluate(progs: Programs, actor, hyper: Hyper, key, n: int) -> EpisodeSums:
    """The learned greedy policy's episodes (see `episodes`), summed."""
    return episodes(progs, actor, hyper, key, n)[0]
