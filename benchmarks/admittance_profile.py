"""Where an admittance control step's time goes, against a fair raw `mjx.step` baseline.

    python benchmarks/admittance_profile.py [--envs 4096] [--law thesis_text thesis_code]
        [--control-dt 0.1] [--settle-dt 0.0] [--out results/bench/admittance_profile.json]

`benchmarks/env_throughput.py` compares the admittance env with raw `mjx.step` under FIXED
controls, an arm at rest whose contact solve converges at once. This profile times, on the
same batch of states from a rollout (arms in motion, cubes grasped), each stage of one
control step alone, every program compiled ahead of time:

- `raw_rest`:   mjx.step x substeps with the state's controls held (the old baseline);
- `raw_replay`: mjx.step x substeps replaying the env's own servo targets (the linear ramp
                from q to q_c, then the settle): the same motion as the env, nothing else.
                This is the fair baseline: physics of the same trajectory;
- `law_ik`:     the law and the IK alone (q_c from the state and a random action);
- `env_step`:   the whole `Environment.step` (law, IK, the servos' substeps, reward,
                termination, auto-reset).

The per-environment cube mass is part of the model in all four, as in the env. Prints a table
of ms per control step and physics steps/s, and the ratios env_step / raw_replay (what the
training loop can keep at most) and raw_rest / raw_replay (what motion costs the solver).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
from _report import best_time, random_steps, write_json

from vicjax import dynamics as dyn
from vicjax import env as vic_env
from vicjax._mjx import mjx

WARM_STEPS = 5  # control steps of random actions before the states are timed


def profile(law: str, n: int, control_dt: float, settle_dt: float) -> dict:
    code = law == "thesis_code"
    cfg = vic_env.EnvConfig(
        phase="lift", interface="admittance", obs="rich", num_envs=n, control_dt=control_dt,
        settle_dt=settle_dt, law=law, servo="gravcomp" if code else "plain",
    )  # fmt: skip
    env = vic_env.UR5Env.create(cfg)
    k = (-12.0, 12.0) if code else (0.0, 1500.0)
    params = vic_env.EnvParams(
        law=dyn.LawParams(k_low=k[0], k_high=k[1], xi=0.2),
        code=dyn.thesis_code_params("lift")._replace(k_high=k[1], k_pd_high=k[1]),
        controller=dyn.CONTROLLERS.index("vic"),
    )
    iface = env.interface
    steps = cfg.substeps + cfg.settle_substeps

    def actions(key):
        return jax.random.uniform(key, (n, 3), minval=-1.0, maxval=1.0)

    def rollout(key, p):
        return random_steps(env, WARM_STEPS)(env.reset(key, p), key, p)

    def one_target(s, a, p):
        return iface.joint_target(env, s, a, p)

    def law_ik(s, key, p):
        return jax.vmap(one_target, in_axes=(0, 0, None))(s, actions(key), p)

    def raw_rest(s):
        def one(s1):
            m, d = env.engine.world(s1.mass, s1.data)
            return jax.lax.fori_loop(0, steps, lambda _, d: mjx.step(m, d), d)

        return jax.vmap(one)(s)

    def raw_replay(s, q_c, p):
        def one(s1, q1):
            return env.engine.run(s1.mass, s1.data, iface.servo_targets(env, s1, q1, p))

        return jax.vmap(one)(s, q_c)

    def env_step(s, key, p):
        return env.step(s, actions(key), p)

    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    state = jax.block_until_ready(jax.jit(rollout)(key, params))
    compile_and_rollout_s = time.perf_counter() - t0
    progs, compile_s = {}, {}
    args = {
        "law_ik": (state, key, params),
        "raw_rest": (state,),
        "env_step": (state, key, params),
    }
    fns = {"law_ik": law_ik, "raw_rest": raw_rest, "env_step": env_step, "raw_replay": raw_replay}
    for name in ("law_ik", "raw_rest", "env_step"):
        t0 = time.perf_counter()
        progs[name] = jax.jit(fns[name]).lower(*args[name]).compile()
        compile_s[name] = time.perf_counter() - t0
    q_c = jax.block_until_ready(progs["law_ik"](state, key, params))
    args["raw_replay"] = (state, q_c, params)
    t0 = time.perf_counter()
    progs["raw_replay"] = jax.jit(raw_replay).lower(*args["raw_replay"]).compile()
    compile_s["raw_replay"] = time.perf_counter() - t0
    seconds = {name: best_time(progs[name], *args[name], repeats=5) for name in progs}
    physics = n * steps
    return {
        "law": law,
        "num_envs": n,
        "substeps_per_control_step": steps,
        "ms_per_control_step": {k: 1e3 * v for k, v in seconds.items()},
        "physics_steps_per_s": {k: physics / v for k, v in seconds.items() if k != "law_ik"},
        "env_over_replay": seconds["raw_replay"] / seconds["env_step"],
        "env_over_rest": seconds["raw_rest"] / seconds["env_step"],
        "rest_over_replay": seconds["raw_replay"] / seconds["raw_rest"],
        "law_ik_share": seconds["law_ik"] / seconds["env_step"],
        "compile_s": compile_s,
        "rollout_with_compile_s": compile_and_rollout_s,
        "device": jax.devices()[0].device_kind,
        "dtype": str(jnp.zeros(()).dtype),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[4096])
    ap.add_argument("--law", nargs="+", default=["thesis_text"], choices=vic_env.LAWS)
    ap.add_argument("--control-dt", type=float, default=0.1)
    ap.add_argument("--settle-dt", type=float, default=0.0)
    ap.add_argument("--out", default="results/bench/admittance_profile.json")
    args = ap.parse_args(argv)
    rows = []
    print(
        f"{'law':<12} {'envs':>6} | ms: {'raw rest':>9} {'raw replay':>10} {'law+IK':>8} "
        f"{'env step':>9} | env/replay rest/replay",
        flush=True,
    )
    for law in args.law:
        for n in args.envs:
            r = profile(law, n, args.control_dt, args.settle_dt)
            rows.append(r)
            ms = r["ms_per_control_step"]
            print(
                f"{law:<12} {n:>6} | {ms['raw_rest']:>13.2f} {ms['raw_replay']:>10.2f} "
                f"{ms['law_ik']:>8.2f} {ms['env_step']:>9.2f} | {r['env_over_replay']:>10.2f} "
                f"{r['rest_over_replay']:>10.2f}",
                flush=True,
            )
    write_json(args.out, rows=rows)


if __name__ == "__main__":
    main()
