"""Spreading work over several devices: meshes, shardings and padding.

Owns the choice of devices (`train.devices`: 1 by default, 0 for every visible device; with
`vicjax.distributed`, every process's), the one-axis `jax.sharding.Mesh` over them, and the
placement of pytrees whose leading axis is the one being spread: a sweep's members, or a single
run's environment batch. Everything else (learner state, replay, keys) is replicated. Programs
stay single jitted functions. The spread axis's independent work (members; environments
stepping) runs under `jax.shard_map`, each device its own share, so a physics engine on the
host (C MuJoCo's callbacks) steps only the worlds of its own device's process; the rest is left
to XLA's partitioner, which inserts the collectives (for a single run: the all-reduce that
averages the gradients over the devices' shares of each batch).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


class DeviceError(ValueError):
    """A device request the machine or the shapes cannot meet (the message names the field)."""


def resolve(count: int) -> list:
    """The devices to use: `count` of them, or all visible ones for 0."""
    devices = jax.devices()
    if count == 0:
        return devices
    if count > len(devices):
        raise DeviceError(
            f"train.devices = {count}, but only {len(devices)} device(s) are visible "
            f"({devices[0].platform}); use 0 for all of them"
        )
    return devices[:count]


def mesh(devices: list, axis: str) -> Mesh:
    return Mesh(np.array(devices), (axis,))


def leading(m: Mesh) -> NamedSharding:
    """Split the leading axis over the mesh's one axis."""
    return NamedSharding(m, PartitionSpec(m.axis_names[0]))


def replicated(m: Mesh) -> NamedSharding:
    return NamedSharding(m, PartitionSpec())


def padded(n: int, devices: int) -> int:
    """The smallest multiple of `devices` that holds n."""
    return -(-n // devices) * devices


def split(fn, sharding: NamedSharding, nargs: int):
    """fn, whose `nargs` arguments and outputs all carry the spread axis first, run under
    shard_map over the sharding's mesh: each device on its own share."""
    spec = sharding.spec
    # check_vma off: the shares never talk to each other, and the learner's `cond`s (a delayed
    # actor update against a skipped one) return constants on one branch
    return jax.shard_map(
        fn, mesh=sharding.mesh, in_specs=(spec,) * nargs, out_specs=spec, check_vma=False
    )


@dataclasses.dataclass(frozen=True, eq=False)
class SplitEnv:
    """A batched environment whose environments are spread over a mesh: `step` and
    `transition` run under shard_map (each device steps its own environments; the parameters
    are replicated), everything else is the wrapped environment's."""

    env: Any
    sharding: NamedSharding

    def __getattr__(self, name):
        return getattr(self.env, name)

    def _split(self, fn):
        spec = self.sharding.spec
        return jax.shard_map(
            fn, mesh=self.sharding.mesh, in_specs=(spec, spec, PartitionSpec()),
            out_specs=spec, check_vma=False,
        )  # fmt: skip

    def step(self, state, action, params):
        return self._split(self.env.step)(state, action, params)

    def transition(self, state, action, params):
        return self._split(self.env.transition)(state, action, params)
