"""Where the thesis code's law comes to rest, and why (issue 33): signed, with the servo apart.

`python benchmarks/rest_error.py [--config experiments/thesis_code/lift_vic_1_4kg.toml]
    [--masses 1 2 3 4] [--k 3 6 9 12] [--episodes 4] [--steps 50] [--out F]`

Under the thesis code's law (SPEC 2b) the commanded position stops moving where the admittance
balances: b = gamma + K e - w_o + s K_a e = 0 with e = x_d - x in cm, w_o the cube's weight
m g e_z in the lift (zero in the approach) and s the sign the code gives K_a (-1 in the lift,
+1 in the approach). The command's rest is then x - x_d = (gamma - w_o) / (K + s K_a) per
axis: gamma (the arm's own gravity term, J^-T g, which the vic and fixed wrenches add and pd's
leaves out) pushes the command UP, and in the lift the cube's weight pulls it down. The arm's
TCP sits where its joint servo leaves it, which is below the command by the servo's sag under
load ("plain" servo) or on it ("gravcomp", which feeds the gravity torque forward). For each
servo, mass and constant K (per cm, every axis), the phase is stepped `--steps` control steps
from its start (no early end) and the table gives, at the end, averaged over `--episodes`
starts:

- `tcp`: x_z - x_d,z of the TCP (cm; positive = above the goal);
- `cmd`: the last command's p_c,z - x_d,z (cm), and `sag` = tcp - cmd (the servo's share);
- `gamma`: gamma_z (N) at the rest, `w_o,z` the cube's weight in the lift (N; 0 in the
  approach, which carries nothing);
- `formula`: (gamma_z - w_o,z) / (K + s K_a) (cm, as a height above the goal): the rest of a
  loop settled with no sag;
- `with sag`: the same balance with the push the sag demands: at rest the command must lead
  the TCP by the sag every step, delta = 0.01 xddot t^2, so the admittance outputs
  b = m_d (cmd - tcp) / (0.01 t^2) (`sag push`, N), and the rest is
  (gamma_z - w_o,z - b) / (K + s K_a). It matching `tcp` says the loop has settled;
- `dist`: the TCP's distance from the goal over the three axes (cm), and the JSON's `*_xyz`
  fields the same balance per axis (the approach's goal is off in x and y too).

Writes the grid as JSON (default results/thesis_code_study/rest_error.json).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import date
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vicjax import config as vcfg  # noqa: E402
from vicjax import dynamics as dyn  # noqa: E402
from vicjax.env import UR5Env  # noqa: E402


def measure(cfg: vcfg.Config, masses, ks, episodes: int, steps: int, seed: int = 0) -> dict:
    n = len(ks) * episodes
    cfg = vcfg.with_values(cfg, {"env.num_envs": n, "env.mass_range": [1.0, 1.0]})
    env = UR5Env.create(cfg.spec().env)
    params = cfg.hyper().env
    k_high = float(params.code.k_high)
    # the vic action whose K is k per cm on every axis
    act = jnp.asarray(np.repeat(np.asarray(ks, np.float64) / k_high, episodes)[:, None]
                      * np.ones(3), jnp.float32)  # fmt: skip
    starts = jax.random.split(jax.random.PRNGKey(seed), episodes)

    def one_mass(mass):
        p = params._replace(mass_low=mass, mass_high=mass)
        s0 = jax.vmap(env.reset_env, in_axes=(0, None))(jnp.tile(starts, (len(ks), 1)), p)

        def body(s, _):
            return jax.vmap(env.step_env, in_axes=(0, 0, None))(s, act, p), None

        s, _ = jax.lax.scan(body, s0, None, length=steps)

        def probe(st, a):
            p_c, _ = env.interface.command(env, st, a, p)
            arm, _, _ = env.law_inputs(st.data, st.goal)
            ts = dyn.task_space(arm.jac, arm.mass, arm.bias, arm.grav, arm.jdot_qdot,
                                p.law.singular_damping)  # fmt: skip
            tcp, _ = env.tcp(st.data)
            return tcp[:3] - st.goal[:3], p_c[:3] - st.goal[:3], ts.gamma[:3]

        return jax.vmap(probe)(s, act)

    t0 = time.perf_counter()
    tcp, cmd, gamma = jax.block_until_ready(jax.jit(jax.vmap(one_mass))(jnp.asarray(masses)))
    wall = time.perf_counter() - t0

    def cell(x, scale=1.0):  # (masses, ks, 3): the mean over the episodes
        x = np.asarray(x, np.float64) * scale
        return x.reshape(len(masses), len(ks), episodes, 3).mean(2)

    code = params.code
    # w_o = m g times the phase's weight direction (e_z in the lift, 0 in the approach), in
    # float64 as the rest of the balance
    e_w = np.asarray(dyn.weight_wrench(cfg.env.phase, 1.0, 1.0), np.float64)[:3]
    w_o = (np.asarray(masses, np.float64) * float(code.gravity))[:, None, None] * e_w
    gam = cell(gamma)
    kk = (np.asarray(ks, np.float64) + float(code.k_a_sign) * float(code.k_a))[None, :, None]
    formula = (gam - w_o) / kk
    tcp_cm, cmd_cm = cell(tcp, 100.0), cell(cmd, 100.0)
    # at rest the command leads the TCP by the servo's sag, so the admittance must push
    # m_d (cmd - tcp) / (0.01 t^2) every step: with it the balance predicts the TCP's rest
    t = float(cfg.env.control_dt)
    lead = float(code.m_d) * (cmd_cm - tcp_cm) / 100.0 / (float(code.step_scale) * t**2)
    with_sag = (gam - w_o - lead) / kk
    z = (..., 2)
    return {
        "masses_kg": list(map(float, masses)),
        "k_per_cm": list(map(float, ks)),
        "episodes": episodes,
        "steps": steps,
        "phase": cfg.env.phase,
        "tcp_cm": tcp_cm[z].tolist(),
        "cmd_cm": cmd_cm[z].tolist(),
        "sag_cm": (tcp_cm - cmd_cm)[z].tolist(),
        "gamma_z_n": gam[z].tolist(),
        "mg_n": (np.asarray(masses, np.float64) * float(code.gravity)).tolist(),
        "formula_cm": formula[z].tolist(),
        "sag_push_n": lead[z].tolist(),
        "formula_with_sag_cm": with_sag[z].tolist(),
        "w_o_z_n": w_o[:, 0, 2].tolist(),
        "distance_cm": np.linalg.norm(tcp_cm, axis=-1).tolist(),
        "tcp_xyz_cm": tcp_cm.tolist(),
        "gamma_xyz_n": gam.tolist(),
        "sag_push_xyz_n": lead.tolist(),
        "formula_with_sag_xyz_cm": with_sag.tolist(),
        "wall_s_with_compile": wall,
    }


def table(servo: str, r: dict) -> str:
    lines = [f"servo {servo}, {r['phase']}: cm above the goal (tcp, cmd, sag = tcp - cmd,"
             " formula), dist (cm, 3 axes); N",
             "| m (kg) | K (/cm) | tcp | cmd | sag | formula | with sag | sag push | gamma_z"
             " | w_o,z | dist |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for i, m in enumerate(r["masses_kg"]):
        for j, k in enumerate(r["k_per_cm"]):
            lines.append(
                f"| {m:.1f} | {k:g} | {r['tcp_cm'][i][j]:+.2f} | {r['cmd_cm'][i][j]:+.2f} | "
                f"{r['sag_cm'][i][j]:+.2f} | {r['formula_cm'][i][j]:+.2f} | "
                f"{r['formula_with_sag_cm'][i][j]:+.2f} | {r['sag_push_n'][i][j]:.1f} | "
                f"{r['gamma_z_n'][i][j]:.1f} | {r['w_o_z_n'][i]:.1f} | "
                f"{r['distance_cm'][i][j]:.2f} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="experiments/thesis_code/lift_vic_1_4kg.toml")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--servos", nargs="+", default=["plain", "gravcomp"])
    ap.add_argument("--masses", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0])
    ap.add_argument("--k", type=float, nargs="+", default=[3.0, 6.0, 9.0, 12.0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--out", type=Path, default=ROOT / "results/thesis_code_study/rest_error.json")
    args = ap.parse_args(argv)
    base = vcfg.load(ROOT / args.config, [*args.set, 'env.engine="mujoco"'])
    if base.env.law != "thesis_code" or base.env.controller != "vic":
        raise SystemExit("rest_error measures the thesis code's law under its vic controller")
    out = {"command": "python benchmarks/rest_error.py " + " ".join(argv or sys.argv[1:]),
           "date": date.today().isoformat(), "config": args.config, "servos": {}}  # fmt: skip
    for servo in args.servos:
        cfg = vcfg.with_values(base, {"env.servo": servo})
        r = measure(cfg, args.masses, args.k, args.episodes, args.steps)
        out["servos"][servo] = r
        print(table(servo, r), flush=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
