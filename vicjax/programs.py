"""The jitted programs of a trainer and the devices they run on.

Owns `Programs` (init, chunk and evaluate of one run, or of a sweep's members vmapped in one
program, either spread over devices, those of several processes too; their ahead-of-time
compilation), the per-process cache that lets runs of equal specs share them (`for_run`,
`for_members`), and the devices a config may ask for (`devices_for`, `device_mesh`: what the
machine, the engine and the batch sizes allow, refused with a ConfigError naming the field).
Running them is `vicjax.rollouts`; what a run records, `vicjax.runner`.
"""

from __future__ import annotations

import collections
import functools
import time

import jax
import jax.numpy as jnp

from vicjax import config as vcfg
from vicjax import parallel
from vicjax.env.engines import engine_class
from vicjax.trainer import (
    Hyper,
    Policy,
    Trainer,
    TrainSpec,
    TrainState,
    make_trainer,
)


class Programs:
    """The jitted entry points of one trainer: init, chunk (its input donated) and evaluate.
    members=True vmaps them over a leading member axis (a sweep: keys and Hyper stacked, one
    program for all members); `sharding` spreads that axis (or, for one run, the environment
    batch, see `place`) over devices."""

    def __init__(self, trainer: Trainer, members: bool = False, sharding=None):
        self.trainer = trainer
        self.members = members
        self.sharding = sharding
        self.compile_s = None
        self._compiled = {}
        init, chunk, evaluate = trainer.init, trainer.chunk, trainer.evaluate
        out = {}
        if members:
            init, chunk, evaluate = jax.vmap(init), jax.vmap(chunk), jax.vmap(evaluate)
            if sharding is not None:
                # members are independent: each device trains its own share
                init = parallel.split(init, sharding, 2)
                chunk = parallel.split(chunk, sharding, 2)
                evaluate = parallel.split(evaluate, sharding, 4)
                out = {"out_shardings": sharding}
        self.init = jax.jit(init, **out)
        self.chunk = jax.jit(chunk, donate_argnums=0, **out)
        self.evaluate = jax.jit(evaluate, **out)

    @property
    def spec(self) -> TrainSpec:
        return self.trainer.spec

    def policy_program(self, act, batched: bool = False):
        """`Trainer.evaluate_policy` for the policy function `act(params, obs) -> action`,
        jitted once per function (one run's programs only). batched=True: vmapped over a
        leading axis of `params` with one key and hyper for all, so P policies play the same
        episodes in one call (the engine steps the P x num_envs worlds together)."""
        if self.members:
            raise ValueError("another policy is evaluated on one run's programs, not a sweep's")
        cache = self.__dict__.setdefault("_policy_programs", {})
        if (act, batched) not in cache:
            fn = functools.partial(self.trainer.evaluate_policy, act)
            cache[act, batched] = jax.jit(jax.vmap(fn, (0, None, None)) if batched else fn)
        return cache[act, batched]

    def put(self, tree):
        """Host values (a sweep's stacked inputs) on the programs' member sharding, as every
        process holds them; unchanged without one or for one run."""
        if self.sharding is None or not self.members:
            return tree
        return jax.device_put(tree, self.sharding)

    def layout(self, ts: TrainState):
        """The shardings of a training state (a pytree like `ts`), or None without a mesh: a
        sweep's members all split; a single run's environments split, its learner
        replicated."""
        split = self.sharding
        if split is None:
            return None
        if self.members:
            return jax.tree.map(lambda _: split, ts)
        rep = parallel.replicated(split.mesh)
        learner = jax.tree.map(lambda _: rep, ts._replace(env=None))
        return learner._replace(env=jax.tree.map(lambda _: split, ts.env))

    def place(self, ts: TrainState) -> TrainState:
        """A single run's state laid out over its mesh (unchanged without a mesh, and for
        sweeps, whose outputs are placed)."""
        if self.sharding is None or self.members:
            return ts
        return jax.device_put(ts, self.layout(ts))

    def compile(self, key, hyper: Hyper) -> Programs:
        """These programs compiled ahead of time for (key, hyper)'s shapes (no execution),
        once per shapes; `compile_s` says how long it took. Threads can compile several at
        once (compilation is CPU work)."""
        sig = (jax.tree.structure((key, hyper)),) + tuple(
            (jnp.shape(x), jnp.result_type(x)) for x in jax.tree.leaves((key, hyper))
        )
        if sig not in self._compiled:
            self._compiled[sig] = self._compile(key, hyper)
        return self._compiled[sig]

    def _compile(self, key, hyper: Hyper) -> Programs:
        t0 = time.perf_counter()
        ts = jax.eval_shape(self.init, key, hyper)
        if self.sharding is not None:
            ts = jax.tree.map(
                lambda x, s: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=s),
                ts, self.layout(ts),
            )  # fmt: skip
        new = object.__new__(Programs)
        new.__dict__.update(self.__dict__)
        new.init = self.init.lower(key, hyper).compile()
        new.chunk = self.chunk.lower(ts, hyper).compile()
        pol = Policy.of(Policy.LEARNED, act_dim=self.spec.td3.act_dim)
        if self.members:
            pol = jax.tree.map(lambda x: jnp.broadcast_to(x, (key.shape[0], *x.shape)), pol)
        new.evaluate = self.evaluate.lower(ts.td3.actor, key, hyper, pol).compile()
        new.compile_s = time.perf_counter() - t0
        return new


_PROGRAMS: dict = {}


def for_run(spec: TrainSpec, devices: int = 1) -> Programs:
    """One run's programs for `spec` spread over `devices` (train.devices), made once per
    process: runs with equal specs (a test suite's, an evaluation after training) share them."""
    key = (spec, devices)
    if key not in _PROGRAMS:
        m = device_mesh(spec, devices)
        trainer = make_trainer(spec, batch_sharding=None if m is None else parallel.leading(m))
        _PROGRAMS[key] = Programs(trainer, sharding=None if m is None else parallel.leading(m))
    return _PROGRAMS[key]


def for_members(spec: TrainSpec, devices: list) -> Programs:
    """A sweep group's programs for `spec`: its members vmapped in one program, spread over
    `devices` (from `devices_for`) when there are several. Made once per process, as one
    run's are: sweeps of equal specs (a test suite's, a notebook's second sweep) share their
    compiled programs instead of compiling them again."""
    key = ("members", spec, tuple(devices))
    if key not in _PROGRAMS:
        split = parallel.leading(parallel.mesh(devices, "members")) if len(devices) > 1 else None
        trainer = make_trainer(spec)
        _PROGRAMS[key] = Programs(trainer, members=True, sharding=split)
    return _PROGRAMS[key]


def devices_for(spec: TrainSpec, devices: int) -> list:
    """The devices `train.devices` asks for (every process's, after
    `distributed.initialize`); refuses what the machine or the engine cannot meet (a
    ConfigError naming the field): an engine declares how many devices one process may give
    it (`Engine.devices_per_process`; C MuJoCo's one pool of host models takes one)."""
    try:
        found = parallel.resolve(devices)
    except parallel.DeviceError as err:
        raise vcfg.ConfigError(str(err)) from None
    per_process = max(collections.Counter(d.process_index for d in found).values())
    most = engine_class(spec.env.engine).devices_per_process
    if most is not None and per_process > most:
        per = "one device" if most == 1 else f"{most} devices"
        raise vcfg.ConfigError(
            f"train.devices = {devices} takes {per_process} devices of one process, but "
            f"env.engine = {spec.env.engine!r} takes {per} per process (it steps a process's "
            f"worlds on that host's CPU threads; start one process per device: --num-processes)"
        )
    return found


def device_mesh(spec: TrainSpec, devices: int):
    """The mesh `train.devices` asks for, or None for one device; refuses what the machine,
    the engine or the batch sizes cannot meet (a ConfigError naming the field)."""
    found = devices_for(spec, devices)
    if len(found) == 1:
        return None
    n = len(found)
    for field, v in (("env.num_envs", spec.num_envs), ("td3.batch_size", spec.batch_size)):
        if v % n:
            raise vcfg.ConfigError(
                f"{field} ({v}) must be a multiple of the {n} devices of train.devices"
            )
    return parallel.mesh(found, "envs")
