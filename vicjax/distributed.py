"""Several processes and hosts as one JAX program: JAX's multi-process runtime (issue 23).

Owns the command-line flags every job that may span processes takes (`--coordinator
HOST:PORT --num-processes N --process-id I`, or `--cluster auto` for JAX's own cluster
detection, such as SLURM's variables), `initialize` (which must run before anything touches a
JAX device), the one writer (process 0 writes metrics, TensorBoard, checkpoints and
summaries), and `host`: a pytree of arrays, some of them spread over every process's devices,
brought whole onto this host as NumPy (every process gets the same values).

After `initialize`, `jax.devices()` lists every process's devices, so the meshes of
`vicjax.parallel` span all processes (`train.devices = 0` takes them all): a sweep's members
or a run's environments are sharded over every process, and XLA's collectives (gloo on CPUs)
average the gradients over all of them. A process that dies stops sending heartbeats; the
others' JAX runtime then ends them (non-zero exit, "the JAX distributed service detected
fatal errors ... another task died") after HEARTBEAT_S seconds instead of leaving them waiting
in a collective.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import numpy as np

HEARTBEAT_S = 15  # s without a peer's heartbeat before the others stop
INIT_TIMEOUT_S = 120  # s to wait for every process to join


@dataclasses.dataclass(frozen=True)
class Processes:
    """This process's place among the job's processes."""

    index: int = 0
    count: int = 1

    @property
    def writer(self) -> bool:
        """Process 0 writes every file of the job; the others compute alone."""
        return self.index == 0


ONE = Processes()  # a job of one process


def add_arguments(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("several processes (JAX's multi-process runtime)")
    g.add_argument("--coordinator", metavar="HOST:PORT", help="process 0's address and port")
    g.add_argument("--num-processes", type=int, metavar="N")
    g.add_argument("--process-id", type=int, metavar="I", help="0 .. N-1; process 0 writes")
    g.add_argument(
        "--cluster",
        choices=("auto", "slurm", "ompi"),
        help="take the processes from the scheduler's variables (JAX's cluster detection: "
        "auto tries each it knows, SLURM's and Open MPI's among them)",
    )


class UsageError(ValueError):
    """Inconsistent multi-process flags (reported in one line, exit status 2)."""


def wanted(args) -> bool:
    return any(
        getattr(args, k, None) is not None
        for k in ("coordinator", "num_processes", "process_id", "cluster")
    )


def check(args) -> None:
    """The flags' own rules, before anything starts."""
    if not wanted(args):
        return
    if args.cluster is not None:
        if any(
            getattr(args, k) is not None for k in ("coordinator", "num_processes", "process_id")
        ):
            raise UsageError("--cluster takes the processes from the scheduler: give no other flag")
        return
    if args.coordinator is None or args.num_processes is None or args.process_id is None:
        raise UsageError("--coordinator, --num-processes and --process-id go together")
    if args.num_processes < 1 or not 0 <= args.process_id < args.num_processes:
        raise UsageError(
            f"--process-id must lie in [0, {args.num_processes - 1}] for --num-processes "
            f"{args.num_processes}, got {args.process_id}"
        )
    host, _, port = args.coordinator.rpartition(":")
    if not host or not port.isdigit():
        raise UsageError(f"--coordinator must be HOST:PORT, got {args.coordinator!r}")


def initialize(args) -> Processes:
    """Joins the job's processes (a no-op without the flags). On CPUs the collectives go
    through gloo. Must run before anything touches a JAX device."""
    check(args)
    if not wanted(args):
        return ONE
    if jax.config.jax_platforms in (None, "", "cpu"):
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kwargs = dict(heartbeat_timeout_seconds=HEARTBEAT_S, initialization_timeout=INIT_TIMEOUT_S)
    if args.cluster is not None:
        method = None if args.cluster == "auto" else args.cluster
        jax.distributed.initialize(cluster_detection_method=method, **kwargs)
    else:
        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id, **kwargs)
    procs = Processes(jax.process_index(), jax.process_count())
    print(
        f"process {procs.index} of {procs.count}: {jax.local_device_count()} local of "
        f"{jax.device_count()} devices; a process that dies stops the others within "
        f"~{HEARTBEAT_S} s",
        flush=True,
    )
    return procs


def host(tree):
    """`tree` on this host as NumPy, whole: arrays spread over other processes' devices are
    gathered from them (every process must call this at the same point)."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(jax.device_get(x))

    return jax.tree.map(one, tree)
