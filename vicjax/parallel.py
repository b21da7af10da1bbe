"""Spreading work over several devices: meshes, shardings and padding.

Owns the choice of devices (`train.devices`: 1 by default, 0 for every visible device), the
one-axis `jax.sharding.Mesh` over them, and the placement of pytrees whose leading axis is the
one being spread: a sweep's members, or a single run's environment batch. Everything else
(learner state, replay, keys) is replicated. Programs stay single jitted functions; XLA's
partitioner splits them along the sharded axis and inserts the collectives (for a single run:
the all-reduce that averages the gradients over the devices' shares of each batch).
"""

from __future__ import annotations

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
