"""The MJX engine (`env.engine = "mjx"`, SPEC section 6): every world steps inside the jitted
program, on whatever device it runs (the GPU engine).

Owns the MJX model of the scene, the cube's mass per world (`with_cube_mass`: body_mass,
body_inertia and body_invweight0 kept consistent, traced, so a vmapped batch has a mass per
world at no cost) and the physics steps. Also MJX's own arm quantities (`mjx_arm_state`: M from
full_m, b from qfrc_bias, the TCP Jacobian and J-dot qdot), which the law never reads: they are
the oracle the tests hold the law's model of the arm (`vicjax.arm_model`) to.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from vicjax._mjx import jac_dot, mjx
from vicjax.arm_model import ArmState
from vicjax.env.types import Physics
from vicjax.robot import Robot


def with_cube_mass(robot: Robot, model: mjx.Model, mass) -> mjx.Model:
    """The model with the cube's mass set to `mass` (a scalar, may be traced).

    The cube keeps its shape, so its inertia scales with m and body_invweight0 (used by the
    contact solver's impedance) with 1/m; the three stay consistent with each other. (C MuJoCo
    needs mj_setConst after such writes: `engine_mujoco` does it.)"""
    b = robot.cube_body
    scale = mass / robot.ref_cube_mass
    ref = robot.mj_model
    return model.replace(
        body_mass=model.body_mass.at[b].set(mass),
        body_inertia=model.body_inertia.at[b].set(jnp.asarray(ref.body_inertia[b]) * scale),
        body_invweight0=model.body_invweight0.at[b].set(
            jnp.asarray(ref.body_invweight0[b]) / scale
        ),
    )


@dataclasses.dataclass(frozen=True, eq=False)
class MjxEngine:
    """MJX's `step` for one world; the environment vmaps it."""

    robot: Robot
    model: mjx.Model
    name: ClassVar[str] = "mjx"
    devices_per_process: ClassVar[int | None] = (
        None  # MJX's worlds are arrays: any number of devices
    )

    @classmethod
    def create(cls, robot: Robot) -> MjxEngine:
        # on this process's own first device: put_model's default is jax.devices()[0], the
        # job's first device, which a process other than process 0 cannot address, and every
        # program closes over the model (issue 36: "Closing over jax.Array that spans
        # non-addressable devices")
        model = mjx.put_model(robot.mj_model, device=jax.local_devices()[0])
        return cls(robot=robot, model=model)

    def world(self, mass, phys: Physics) -> tuple[mjx.Model, mjx.Data]:
        """The world's model (its cube's mass) and its data at `phys`. Nothing else of a data
        outlives a control step: with the warm start disabled every step starts its solve
        from the unconstrained acceleration, so qpos, qvel and ctrl determine the rest."""
        m = with_cube_mass(self.robot, self.model, mass)
        d = mjx.make_data(m).replace(qpos=phys.qpos, qvel=phys.qvel, ctrl=phys.ctrl)
        return m, d

    def batch(self, mass, phys: Physics):
        """(models, data, model_axes): a batch of worlds (a leading axis of mass and phys) as
        MJX itself steps them, `jax.vmap(mjx.step, in_axes=(model_axes, 0))(models, data)`:
        the raw baseline the benchmarks hold the environment to."""
        axes = jax.tree.map(lambda _: None, self.model)
        axes = axes.replace(body_mass=0, body_inertia=0, body_invweight0=0)
        models, data = jax.vmap(self.world, out_axes=(axes, 0))(mass, phys)
        return models, data, axes

    def _peak(self, d: mjx.Data):
        """The start of a period's sensor maxima (None in a scene without sensors)."""
        n = self.robot.mj_model.nsensordata
        return jnp.full((n,), -jnp.inf, d.qpos.dtype) if n else None

    @staticmethod
    def _fold(peak, d: mjx.Data):
        # mjx.step computes the sensors in its forward pass, on the state it then integrates
        return None if peak is None else jnp.maximum(peak, d.sensordata)

    def run(self, mass, phys: Physics, ctrl) -> Physics:
        m, d = self.world(mass, phys)

        def body(carry, c):
            d, peak = carry
            d = mjx.step(m, d.replace(ctrl=c))
            return (d, self._fold(peak, d)), None

        (d, peak), _ = jax.lax.scan(body, (d, self._peak(d)), ctrl)
        return Physics(d.qpos, d.qvel, d.ctrl, peak)

    def run_closed(self, mass, phys: Physics, steps: int, control) -> Physics:
        m, d = self.world(mass, phys)

        def body(_, carry):
            d, peak = carry
            u = control(Physics(d.qpos, d.qvel, d.ctrl))
            d = mjx.step(m, d.replace(ctrl=u))
            return d, self._fold(peak, d)

        d, peak = jax.lax.fori_loop(0, steps, body, (d, self._peak(d)))
        return Physics(d.qpos, d.qvel, d.ctrl, peak)


# ---- MJX's own arm quantities: the test oracle of vicjax.arm_model --------------------------
def mjx_arm_state(robot: Robot, m: mjx.Model, d: mjx.Data) -> ArmState:
    """What MJX computes for the arm, from data whose smooth stages are current (after
    `mjx.forward`): the TCP site's pose, its Jacobian and J-dot qdot over the arm's dofs, the
    arm block of full_m, qfrc_bias and g (qfrc_bias at zero velocity)."""
    dof = robot.arm_dof
    pos = d.site_xpos[robot.tcp_site]
    rot = d.site_xmat[robot.tcp_site].reshape(3, 3)
    jacp, jacr = mjx.jac(m, d, pos, robot.tcp_body)
    jac = jnp.concatenate([jacp[dof].T, jacr[dof].T], axis=0)
    jdp, jdr = jac_dot(m, d, pos, robot.tcp_body)
    qdot = d.qvel[dof]
    jdot_qdot = jnp.concatenate([jdp[dof].T @ qdot, jdr[dof].T @ qdot])
    still = d.replace(qvel=jnp.zeros_like(d.qvel), cvel=jnp.zeros_like(d.cvel))
    return ArmState(
        q=d.qpos[robot.arm_qpos],
        qdot=qdot,
        pos=pos,
        rot=rot,
        jac=jac,
        jdot_qdot=jdot_qdot,
        mass=mjx.full_m(m, d)[jnp.ix_(dof, dof)],
        bias=d.qfrc_bias[dof],
        grav=mjx.rne(m, still).qfrc_bias[dof],
    )
