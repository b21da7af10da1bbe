"""The C MuJoCo engine (`env.engine = "mujoco"`, SPEC section 6): the batch's worlds step in
MuJoCo's reference C implementation on the CPU's threads (`mujoco.rollout`, one thread per
core), called from inside the jitted program through `jax.pure_callback`.

Owns the host side of those worlds: one host `MjModel` per world, so each has its own cube mass
(body_mass and body_inertia written, then `mj_setConst`, because C MuJoCo fixes the mass matrix
of a simple body such as the cube at compile time), one `MjData` per thread, and the persistent
thread pool. Everything else (the law, IK, rewards, resets) stays in JAX: a physics step is
the only thing that crosses to the host, and under `jax.vmap` (the environment batch, a
sweep's members) one call carries every world of the batch (`vmap_method="broadcast_all"`).

Agreement with MJX is part of the contract (tests/test_engines.py): the worlds are the same
scene with the same per-world cube mass as `engine_mjx.with_cube_mass` writes; two things are
set here so that the two engines meet:
- autoreset is disabled: C MuJoCo would otherwise quietly reset a world whose accelerations
  blow up, where MJX lets the NaN through to the environment's divergence check;
- `stat.meaninertia` is kept at the scene's after mj_setConst: both solvers scale their stopping
  test by it, and MJX's model keeps the compiled value whatever the cube's mass.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import threading
from typing import ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from vicjax.env.types import Physics
from vicjax.robot import Robot


def cpu_threads() -> int:
    """The cores this process may run on (the rollout pool's threads)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


class HostWorlds:
    """The batch's worlds on the host. `step(mass, qpos, qvel, ctrl)` takes arrays with any
    leading batch shape (masses (...,), qpos (..., nq), qvel (..., nv), ctrl (..., n, nu)), steps
    every world n physics steps and returns its (qpos, qvel) in the inputs' dtype. A model per
    world is kept between calls and touched only where that world's mass changed (a new
    episode), so the per-step cost is the physics alone."""

    def __init__(self, robot: Robot, nthread: int | None = None):
        base = copy.copy(robot.mj_model)
        base.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self.nq, self.nv, self.nu = base.nq, base.nv, base.nu
        full = mujoco.mj_stateSize(base, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
        if full != 1 + self.nq + self.nv:  # time, qpos, qvel: no activations, plugins, history
            raise ValueError(
                f"the C MuJoCo engine needs a scene whose physics state is time, qpos and qvel; "
                f"this one has {full - 1 - self.nq - self.nv} more entries (activations, plugins)"
            )
        self.nstate = full
        self.nsens = base.nsensordata
        self.cube = robot.cube_body
        self.ref_mass = float(base.body_mass[self.cube])
        self.ref_inertia = np.array(base.body_inertia[self.cube])
        self.meaninertia = float(base.stat.meaninertia)
        self.base = base
        self.nthread = cpu_threads() if nthread is None else nthread
        self._pool = mj_rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self._datas = [mujoco.MjData(base) for _ in range(max(1, self.nthread))]
        self._scratch = mujoco.MjData(base)
        self._models: list[mujoco.MjModel] = []
        self._masses = np.empty(0)
        self._buffers: dict = {}
        self._lock = threading.Lock()

    def set_mass(self, model: mujoco.MjModel, mass: float) -> None:
        """The cube of `model` at `mass` kg, its compile-time constants recomputed."""
        model.body_mass[self.cube] = mass
        model.body_inertia[self.cube] = self.ref_inertia * (mass / self.ref_mass)
        mujoco.mj_setConst(model, self._scratch)
        model.stat.meaninertia = self.meaninertia  # as MJX's model (see the module docstring)

    def models(self, masses: np.ndarray) -> list[mujoco.MjModel]:
        """One model per world with its cube at masses[i]; only changed worlds are rewritten."""
        n = masses.shape[0]
        while len(self._models) < n:
            self._models.append(copy.copy(self.base))
        if self._masses.shape[0] < n:
            self._masses = np.concatenate([self._masses, np.full(n - self._masses.shape[0], -1.0)])
        for i in np.flatnonzero(self._masses[:n] != masses):
            self.set_mass(self._models[i], float(masses[i]))
            self._masses[i] = masses[i]
        return self._models[:n]

    def _buffer(self, n: int, nstep: int):
        key = (n, nstep)
        if key not in self._buffers:
            self._buffers = {  # one shape at a time: a new batch or horizon replaces the old
                key: (
                    np.zeros((n, self.nstate)),
                    np.empty((n, nstep, self.nstate)),
                    np.empty((n, nstep, self.nsens)),
                )
            }
        return self._buffers[key]

    def step(self, mass, qpos, qvel, ctrl):
        """(qpos, qvel) after the steps, and each sensor's largest reading over them where the
        scene has sensors."""
        lead = np.shape(mass)
        n = int(np.prod(lead, dtype=np.int64))
        nstep = np.shape(ctrl)[-2]
        dtype_q, dtype_v = np.asarray(qpos).dtype, np.asarray(qvel).dtype
        masses = np.asarray(mass, np.float64).reshape(n)
        control = np.ascontiguousarray(np.asarray(ctrl, np.float64).reshape(n, nstep, self.nu))
        with self._lock:
            models = self.models(masses)
            start, states, sensors = self._buffer(n, nstep)
            start[:, 0] = 0.0
            start[:, 1 : 1 + self.nq] = np.asarray(qpos, np.float64).reshape(n, self.nq)
            start[:, 1 + self.nq :] = np.asarray(qvel, np.float64).reshape(n, self.nv)
            self._pool.rollout(
                models, self._datas, start, control, skip_checks=True, nstep=nstep,
                state=states, sensordata=sensors,
            )  # fmt: skip
            last = states[:, -1]
            q = last[:, 1 : 1 + self.nq].astype(dtype_q)
            v = last[:, 1 + self.nq :].astype(dtype_v)
            peak = sensors.max(axis=1).astype(dtype_q) if self.nsens else None
        out = q.reshape(*lead, self.nq), v.reshape(*lead, self.nv)
        return out if peak is None else (*out, peak.reshape(*lead, self.nsens))


@dataclasses.dataclass(frozen=True, eq=False)
class MujocoEngine:
    """C MuJoCo's worlds behind the engine contract (`vicjax.env.engines`)."""

    robot: Robot
    worlds: HostWorlds
    name: ClassVar[str] = "mujoco"
    devices_per_process: ClassVar[int | None] = 1  # one pool of host models per process

    @classmethod
    def create(cls, robot: Robot, nthread: int | None = None) -> MujocoEngine:
        return cls(robot=robot, worlds=HostWorlds(robot, nthread))

    def run(self, mass, phys: Physics, ctrl) -> Physics:
        out = (
            jax.ShapeDtypeStruct(phys.qpos.shape, phys.qpos.dtype),
            jax.ShapeDtypeStruct(phys.qvel.shape, phys.qvel.dtype),
        )
        nsens = self.worlds.nsens
        if nsens:
            out += (jax.ShapeDtypeStruct((nsens,), phys.qpos.dtype),)
        res = jax.pure_callback(
            self.worlds.step, out, mass, phys.qpos, phys.qvel, ctrl, vmap_method="broadcast_all"
        )
        return Physics(res[0], res[1], ctrl[-1], res[2] if nsens else None)

    def run_closed(self, mass, phys: Physics, steps: int, control) -> Physics:
        nsens = self.worlds.nsens

        def body(_, p):
            u = control(p)
            nxt = self.run(mass, p, u[None])
            return nxt if not nsens else nxt._replace(sensed=jnp.maximum(p.sensed, nxt.sensed))

        start = phys._replace(
            sensed=jnp.full((nsens,), -jnp.inf, phys.qpos.dtype) if nsens else None
        )
        return jax.lax.fori_loop(0, steps, body, start)
