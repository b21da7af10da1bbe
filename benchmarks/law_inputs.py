"""What the law's own model of the arm costs or saves on MJX, against reading MJX's quantities.

    python benchmarks/law_inputs.py [--envs 1024 4096 16384] [--control-dt 0.1]
        [--out results/bench/law_inputs.json]

Until 2026-12-15 the law read M, b, g, J and J-dot qdot from MJX (`refresh_arm`: kinematics,
centres of mass, CRB, body velocities, RNE, then mj_jac, jac_dot, full_m and a second RNE for
g), and the torque law ran inside the physics step between MJX's velocity and actuation stages
(`controlled_step`), reusing that step's kinematics. Now it reads them from
`vicjax.arm_model` (pure JAX on q and qdot), on every engine. On the same batch of grasped,
moving states (a rollout of random actions), each program compiled ahead of time, best of 5:

- `inputs_mjx`:   the law's inputs from MJX's stages, as the old path computed them;
- `inputs_model`: the same inputs from the arm model (`arm_model.arm_state`);
- `torque_old`:   10 control steps of the torque environment with the old per-step law
                  (MJX's quantities at each physics step, inside MJX's step);
- `torque_new`:   the same 10 control steps as the environment runs them now (the arm
                  model's law, then `mjx.step`).

Prints a table (ms per call, and new/old ratios) and writes JSON.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import jax.numpy as jnp
from _report import best_time, random_steps, write_json

from vicjax import arm_model
from vicjax import dynamics as dyn
from vicjax import env as vic_env
from vicjax._mjx import mjx
from vicjax.env.engine_mjx import mjx_arm_state

CONTROL_STEPS = 10
WARM_STEPS = 3


def _mjx_refresh(m, d):
    """The smooth stages the old law read (the former robot.refresh_arm)."""
    for stage in (mjx.kinematics, mjx.com_pos, mjx.crb, mjx.com_vel, mjx.rne):
        d = stage(m, d)
    return d


@dataclasses.dataclass(frozen=True, eq=False)
class OldTorque(vic_env.TorqueInterface):
    """The torque interface as it ran before the arm model: the law between MJX's velocity and
    actuation stages of each physics step, on MJX's own M, b, g and Jacobians."""

    def control(self, env, state, action, params):
        r, law = env.robot, params.law
        m, d = env.engine.world(state.mass, state.data)
        limit = jnp.asarray(r.torque_limit, d.qpos.dtype)
        r_grasp = env.grasp_rotation(d.qpos.dtype)

        def torque(dd):
            s = mjx_arm_state(r, m, dd)
            err = jnp.concatenate(
                [state.goal - s.pos, vic_env.kinematics.orientation_error(s.rot, r_grasp)]
            )
            ts = dyn.task_space(s.jac, s.mass, s.bias, s.grav, s.jdot_qdot, law.singular_damping)
            xdot = s.jac @ s.qdot
            tau = dyn.torque_command(params.controller, action, err, xdot, ts, s.jac, limit, law)
            return dd.ctrl.at[r.arm_act].set(tau)

        def step(_, dd):
            dd = mjx.fwd_velocity(m, mjx.fwd_position(m, dd))
            dd = dd.replace(ctrl=torque(dd))
            dd = mjx.fwd_acceleration(m, mjx.fwd_actuation(m, dd))
            return mjx.implicit(m, mjx.solve(m, dd))

        d = jax.lax.fori_loop(0, env.cfg.substeps, step, d)
        return vic_env.Physics(d.qpos, d.qvel, d.ctrl)


def measure(n: int, control_dt: float) -> dict:
    cfg = vic_env.EnvConfig(
        phase="lift", interface="torque", obs="rich", num_envs=n, control_dt=control_dt
    )
    env = vic_env.UR5Env.create(cfg)
    old = dataclasses.replace(env, interface=OldTorque())
    params = vic_env.EnvParams(law=dyn.LawParams(k_low=0.0, k_high=1500.0, xi=0.2))
    r = env.robot

    def rollout(key, p):
        return random_steps(env, WARM_STEPS)(env.reset(key, p), key, p)

    def inputs_mjx(s):
        def one(mass, phys):
            m, d = env.engine.world(mass, phys)
            return mjx_arm_state(r, m, _mjx_refresh(m, d))

        return jax.vmap(one)(s.mass, s.data)

    def inputs_model(s):
        return jax.vmap(arm_model.arm_state)(s.data.qpos[:, r.arm_qpos], s.data.qvel[:, r.arm_dof])

    key = jax.random.PRNGKey(0)
    state = jax.block_until_ready(jax.jit(rollout)(key, params))
    progs = {
        "inputs_mjx": (inputs_mjx, (state,)),
        "inputs_model": (inputs_model, (state,)),
        "torque_old": (random_steps(old, CONTROL_STEPS), (state, key, params)),
        "torque_new": (random_steps(env, CONTROL_STEPS), (state, key, params)),
    }
    ms = {}
    for name, (fn, args) in progs.items():
        compiled = jax.jit(fn).lower(*args).compile()
        ms[name] = 1e3 * best_time(compiled, *args, repeats=5)
    return {
        "num_envs": n,
        "substeps": cfg.substeps,
        "ms": ms,
        "inputs_model_over_mjx": ms["inputs_model"] / ms["inputs_mjx"],
        "torque_new_over_old": ms["torque_new"] / ms["torque_old"],
        "physics_steps_per_s_new": CONTROL_STEPS * cfg.substeps * n / (ms["torque_new"] / 1e3),
        "physics_steps_per_s_old": CONTROL_STEPS * cfg.substeps * n / (ms["torque_old"] / 1e3),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--control-dt", type=float, default=0.1)
    ap.add_argument("--out", default="results/bench/law_inputs.json")
    args = ap.parse_args(argv)
    print(
        f"{'envs':>6} | ms: {'inputs MJX':>10} {'inputs model':>12} {'torque old':>10} "
        f"{'torque new':>10} | model/MJX new/old",
        flush=True,
    )
    rows = []
    for n in args.envs:
        row = measure(n, args.control_dt)
        rows.append(row)
        ms = row["ms"]
        print(
            f"{n:>6} | {ms['inputs_mjx']:>14.2f} {ms['inputs_model']:>12.2f} "
            f"{ms['torque_old']:>10.1f} {ms['torque_new']:>10.1f} | "
            f"{row['inputs_model_over_mjx']:>9.3f} {row['torque_new_over_old']:>7.3f}",
            flush=True,
        )
    write_json(args.out, control_steps_per_call=CONTROL_STEPS, rows=rows)


if __name__ == "__main__":
    main()
