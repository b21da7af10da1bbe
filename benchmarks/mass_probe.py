"""Does a policy use the cube's mass, and could it? Measurements on a saved policy (issue 21).

`python benchmarks/mass_probe.py RUN_DIR [RUN_DIR ...] [--episodes N] [--out F]`

For each run (a training's folder or a sweep's saved member policy) it rolls the greedy
policy out on the run's own evaluation episodes and records every step's observation and
action with the episode's (never observed) cube mass. Then, per step of the episode:
- `k_z_slope`: how the chosen K_z grows with the mass (least squares, N/m per kg) and its
  correlation with the mass: what the policy makes of the mass;
- `r2_linear`: how much of the mass a ridge regression on that step's observation explains
  (R^2 on held-out episodes, half of them): whether the mass is in what the policy sees,
  in a form a linear read-out finds;
- `r2_sag`: the same for the one physical feature the law predicts, the sag
  K_z (z_d - z) / g at rest (the law never sees the cube, so its spring carries m g):
  whether the information is there but buried (tiny differences of scaled positions);
- `sag_mm_per_kg`: the sag's growth with the mass in the observation's own units, and as
  millimetres: the size of the signal the actor's first layer has to resolve.
Prints a table per run and writes the JSON (default RUN_DIR/mass_probe.json, or --out for
all runs together).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import numpy as np

from vicjax import programs, runner
from vicjax.dynamics import GRAVITY
from vicjax.env import UR5Env
from vicjax.td3 import td3_act
from vicjax.trainer import first_episodes


def rollout(run, n: int):
    """(obs (T, B, D) before each action, actions' K (T, B, 3) in N/m, live (T, B), mass (B,),
    goal (B, 3)) of the greedy policy on the run's evaluation episodes."""
    cfg = run.config
    progs = programs.for_run(cfg.spec(), cfg.train.devices)
    env, hyper = progs.trainer.env, cfg.hyper()
    _, k_eval = runner.run_keys(cfg.train.seed)
    p = hyper.env

    @jax.jit
    def one(actor, key):
        k_reset, k_policy = jax.random.split(key)
        s0 = env.reset(k_reset, p)

        def record(s, action, nxt):
            k = jax.vmap(lambda a: env.interface.stiffness(p.controller, a, p))(action)
            return s.obs, k

        ep = first_episodes(env, lambda obs, k: td3_act(actor, obs), s0, p, record, k_policy)
        return ep.record, ep.live, s0.mass, s0.goal

    rounds = []
    for key in jax.random.split(k_eval, -(-n // cfg.env.num_envs)):
        (obs, k), live, mass, goal = one(run.actor, key)
        rounds.append(tuple(np.asarray(x) for x in (obs, k, live, mass, goal)))
    obs, k, live = (np.concatenate([r[i] for r in rounds], axis=1) for i in range(3))
    mass, goal = (np.concatenate([r[i] for r in rounds]) for i in (3, 4))
    return obs, k, live, mass, goal


def r2_holdout(x: np.ndarray, y: np.ndarray, ridge: float = 1e-6) -> float:
    """R^2 of a ridge regression of y on x (with intercept), fitted on the first half of the
    rows and scored on the second."""
    h = x.shape[0] // 2
    x = np.concatenate([x, np.ones((x.shape[0], 1))], axis=1)
    mu, sd = x[:h].mean(0), x[:h].std(0)
    sd[sd < 1e-12] = 1.0
    mu[-1], sd[-1] = 0.0, 1.0
    z = (x - mu) / sd
    w = np.linalg.solve(z[:h].T @ z[:h] + ridge * h * np.eye(z.shape[1]), z[:h].T @ y[:h])
    res = y[h:] - z[h:] @ w
    return float(1.0 - res.var() / y[h:].var())


def probe(obs, k, live, mass, goal) -> dict:
    z = np.asarray(UR5Env.obs_position(obs[..., :3]))[..., 2]  # (T, B) TCP height, m
    steps = []
    for t in range(obs.shape[0]):
        sel = live[t]
        if sel.sum() < 16:
            break
        m, kz = mass[sel], k[t, sel, 2]
        # the sag the spring of the previous step carries (the first step has none yet)
        k_prev = k[t - 1, sel, 2] if t > 0 else np.full_like(kz, np.nan)
        sag = k_prev * (goal[sel, 2] - z[t, sel]) / GRAVITY
        slope = np.polyfit(m, kz, 1)[0]
        corr = float(np.corrcoef(m, kz)[0, 1]) if kz.std() > 0 else 0.0
        dz = goal[sel, 2] - z[t, sel]
        steps.append(
            {
                "t": t,
                "k_z_mean": float(kz.mean()),
                "k_z_slope_n_per_m_per_kg": float(slope),
                "k_z_mass_corr": corr,
                "r2_linear": r2_holdout(obs[t, sel].astype(np.float64), m),
                "r2_sag": float("nan") if t == 0 else r2_holdout(sag[:, None], m),
                "sag_mm_per_kg": float(np.polyfit(m, dz, 1)[0] * 1e3),
                "sag_obs_units_per_kg": float(np.polyfit(m, obs[t, sel, 2], 1)[0]),
            }
        )
    return {"episodes": int(mass.size), "steps": steps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dirs", nargs="+")
    ap.add_argument("--episodes", type=int, default=1024)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    every = {}
    for rd in args.run_dirs:
        run = runner.restore(rd)
        res = {"run": rd, **probe(*rollout(run, args.episodes))}
        every[rd] = res
        print(f"{rd} ({res['episodes']} episodes)")
        print("   t | K_z mean | dK_z/dm (N/m/kg) | corr(K_z, m) | R2 obs | R2 sag | sag mm/kg")
        for s in res["steps"]:
            if s["t"] % 5 == 0 or s["t"] == len(res["steps"]) - 1:
                print(
                    f"{s['t']:>4} | {s['k_z_mean']:>8.0f} | {s['k_z_slope_n_per_m_per_kg']:>16.1f}"
                    f" | {s['k_z_mass_corr']:>12.2f} | {s['r2_linear']:>6.2f} | "
                    f"{s['r2_sag']:>6.2f} | {s['sag_mm_per_kg']:>9.2f}"
                )
        if args.out is None:
            Path(rd, "mass_probe.json").write_text(json.dumps(res, indent=1) + "\n")
    if args.out is not None:
        Path(args.out).write_text(json.dumps(every, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
