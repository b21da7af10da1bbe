"""Every trainer a user would pick instead, on one task, one budget, one judge (issue 31).

Task: the precision lift as its REPORT kept it (torque interface, obs "rich_error", 1-4 kg;
results/precision_lift/try_error_obs/config.toml; `vicjax/PrecisionLift-v0` is the same
environment), on the C MuJoCo engine. Trainers (benchmarks/_peers_trainers.py): vicjax TD3,
Stable-Baselines3 TD3, SBX CrossQ, rejax TD3 (on the gymnax adapter), Brax SAC and PPO (on
vicjax.brax_env), each with its documented defaults and with one setting suited to the task.

Budget: the same wall clock for every trainer (15 minutes by default), its compilation and
set-up included, each in a fresh process: the clock starts before the trainer builds anything
and the trainer stops at the first look at which another piece of training as long as the
last would pass the budget. Training keeps snapshots of the policy; judging
comes after the budget, outside it, the same for everyone:

- the learning curve: every snapshot (every 15 s for the first two minutes, then every 30 s,
  then every minute) on the same 128 curve episodes (a key no choice was made on), return,
  held and success, against wall clock and env steps;
- the final policy on the 1024 episodes of vicjax's own members (the key of the study's
  comparison, `runner.run_keys(0)[1]`), against the study's best constant, its per-mass
  oracle, the thesis's fixed K and random actions on those episodes (`baselines`, below),
  by `vicjax.compare.judge`: return, held, paired gains with 95% CIs.

    python benchmarks/peers.py baselines             # once: the judge's baselines
    python benchmarks/peers.py train sb3_td3 suited 0 [--budget 900]
    python benchmarks/peers.py all [--budget 900]    # every run not yet done, then report
    python benchmarks/peers.py report [--out DIR]    # table, curves.png, peers.json

Every run writes results/peers/runs/NAME/run.json (settings, versions, command, snapshots'
curve points, the final judgement) and policy.npz (the final parameters). `all` skips runs
whose run.json exists, so it goes on where it stopped; `--pause-file F` makes it wait
between runs while F exists (so the machine can do other work without sharing a budget).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from vicjax import compare, programs, rollouts, runner  # noqa: E402
from vicjax import config as vcfg  # noqa: E402
from vicjax.td3 import td3_init  # noqa: E402
from vicjax.trainer import Policy  # noqa: E402

OUT = ROOT / "results" / "peers"
TASK = ROOT / "results" / "precision_lift" / "try_error_obs" / "config.toml"
STUDY = ROOT / "results" / "precision_lift" / "try_error_obs" / "comparison_000.json"
JUDGE_EPISODES = 1024
CURVE_EPISODES = 128
CURVE_SEED = 31_031  # the curve episodes' key: drawn for this benchmark, used nowhere else
# when snapshots are kept (s of wall clock): dense early, where the trainers part
SNAPSHOT_S = (*range(15, 120, 15), *range(120, 300, 30), *range(300, 3600, 60))
BUDGET_S = 900.0
SEEDS = {"suited": (0, 1, 2), "defaults": (0,)}
ORDER = ("vicjax_td3", "sb3_td3", "sbx_crossq", "rejax_td3", "brax_sac", "brax_ppo")


class Clock:
    """The wall-clock budget and the policy snapshots of one training run."""

    def __init__(self, budget: float, schedule=SNAPSHOT_S):
        self.budget, self.schedule = budget, tuple(float(t) for t in schedule)
        self.t0 = time.perf_counter()
        self.last_look = self.t0
        self.next_snap = self.schedule[0]
        self.env_steps = 0
        self.looks = 0
        self.snapshots: list[dict] = []

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def snap(self, env_steps: int, params) -> bool:
        """A look from the trainer's loop: keeps a snapshot at the first look past each time
        of the schedule (and at the last look); False once another piece as long as the last
        would pass the budget.
        `params` may be a function that returns them (taken only when a snapshot is kept)."""
        now = time.perf_counter()
        elapsed, piece = now - self.t0, now - self.last_look
        self.last_look = now
        self.looks += 1
        self.env_steps = int(env_steps)
        go_on = elapsed + piece <= self.budget
        if not go_on or elapsed >= self.next_snap:
            p = params() if callable(params) else params
            self.snapshots.append(
                {"wall_s": elapsed, "env_steps": int(env_steps), "params": jax.device_get(p)}
            )
            later = [t for t in self.schedule if t > elapsed]
            self.next_snap = later[0] if later else float("inf")
        return go_on


# ---- the judge ----------------------------------------------------------------------------------
def task_config(num_envs: int, engine: str = "mujoco") -> vcfg.Config:
    return vcfg.with_values(vcfg.load(TASK), {"env.num_envs": num_envs, "env.engine": engine})


def curve_episodes(engine: str) -> int:
    """The curve's episodes: 128 on the C engine; on MJX (a GPU) 1024, in the judge's one
    program (each compiled MJX program costs a minute of the GPU's time)."""
    return CURVE_EPISODES if engine == "mujoco" else JUDGE_EPISODES


def judge_keys():
    """(judge key, curve key): the study's comparison key (member 0's evaluation key) and this
    benchmark's own."""
    return runner.run_keys(0)[1], jax.random.PRNGKey(CURVE_SEED)


def _programs(num_envs: int, engine: str = "mujoco"):
    cfg = task_config(num_envs, engine)
    return programs.for_run(cfg.spec()), cfg.hyper()


def _vicjax_rounds(progs, hyper, key, n, kind, action=None, controller=None):
    """A vicjax policy kind (constant, random) on the episodes of `key`."""
    actor = td3_init(jax.random.PRNGKey(0), progs.spec.td3).actor  # unread by these kinds
    if controller is not None:
        from vicjax import dynamics as dyn

        hyper = hyper._replace(env=hyper.env._replace(controller=dyn.CONTROLLERS.index(controller)))
    pol = rollouts.policy(progs, kind, action)
    return compare.outcomes(rollouts.rounds(progs, actor, hyper, key, n, pol))


def baselines(engine: str = "mujoco") -> dict:
    """The study's baselines, per episode, on the judge's and the curve's episodes: the best
    constant and the per-mass oracle constants as the study chose them (its comparison), the
    thesis's fixed K and random actions. On the C engine the best constant's and the oracle's
    means must be the study's own (the same episodes, the same outcomes): checked. On MJX
    (the GPU's comparison) they differ by the engines' float32/float64 arithmetic."""
    study = json.loads(STUDY.read_text())
    actions = np.asarray(study["grid"]["actions"], np.float32)
    best = study["best_constant"]["index"]
    judge_key, curve_key = judge_keys()
    out = {}
    parts = (("judge", judge_key, JUDGE_EPISODES), ("curve", curve_key, curve_episodes(engine)))
    for name, key, n in parts:
        progs, hyper = _programs(n, engine)
        t0 = time.perf_counter()
        res = {"best_constant": _vicjax_rounds(progs, hyper, key, n, Policy.CONSTANT,
                                               actions[best])}  # fmt: skip
        res["random"] = _vicjax_rounds(progs, hyper, key, n, Policy.RANDOM)
        res["fixed"] = _vicjax_rounds(progs, hyper, key, n, Policy.CONSTANT, np.zeros(3),
                                      controller="fixed")  # fmt: skip
        mass = res["best_constant"]["mass"]
        edges, fine = compare.fine_mass_bins(mass)
        lo_to_const = {round(b["mass_kg"][0], 6): b["constant"] for b in study["oracle"]["bins"]}
        per = {}
        oracle = {k: np.zeros_like(v) for k, v in res["best_constant"].items()}
        for b in range(len(edges) - 1):
            sel = fine == b
            if not sel.any():
                continue
            # the study's choice for this bin (on the judge's episodes; the curve's take it)
            i = lo_to_const.get(round(float(edges[b]), 6), best)
            if i not in per:
                per[i] = _vicjax_rounds(progs, hyper, key, n, Policy.CONSTANT, actions[i])
            for k in oracle:
                oracle[k][sel] = per[i][k][sel]
        res["oracle"] = oracle
        res["seconds"] = time.perf_counter() - t0
        out[name] = res
    j = out["judge"]
    for base, field in (("best_constant", "best_constant"), ("oracle", "oracle")):
        if engine != "mujoco":
            break
        got, want = j[base]["reward"].mean(), study[field]["reward"]
        if abs(got - want) > 1e-3 * max(1.0, abs(want)):
            raise SystemExit(
                f"the judge's episodes are not the study's: {base} returns {got:.4f} here, "
                f"{want:.4f} in {STUDY.relative_to(ROOT)}"
            )
    return out


def _load_baselines(out: Path) -> dict:
    raw = json.loads((out / "baselines.json").read_text())
    return {
        part: {
            b: {k: np.asarray(v) for k, v in o.items()}
            for b, o in raw[part].items()
            if isinstance(o, dict)
        }  # fmt: skip
        for part in ("judge", "curve")
    }


def judge_run(trained, clock, out: Path = OUT, engine: str = "mujoco") -> dict:
    """Every snapshot on the curve episodes; the last one on the judge's, against the
    baselines in `out` (compare.judge), on `engine`."""
    base = _load_baselines(out)
    judge_key, curve_key = judge_keys()
    t0 = time.perf_counter()
    n_curve = curve_episodes(engine)
    progs, hyper = _programs(n_curve, engine)
    curve = []
    for s in clock.snapshots:
        rounds = rollouts.policy_rounds(progs, trained.act, s["params"], hyper, curve_key, n_curve)
        o = compare.outcomes(rounds)
        means = {k: float(o[k].mean()) for k in ("reward", "held", "success")}
        curve.append({"wall_s": s["wall_s"], "env_steps": s["env_steps"], **means})
    progs, hyper = _programs(JUDGE_EPISODES, engine)
    final = clock.snapshots[-1]
    rounds = rollouts.policy_rounds(
        progs, trained.act, final["params"], hyper, judge_key, JUDGE_EPISODES
    )
    own = compare.outcomes(rounds)
    mass = own.pop("mass")
    if not np.array_equal(mass, base["judge"]["best_constant"]["mass"]):
        raise RuntimeError("the policy was judged on other episodes than the baselines")
    baselines_j = {k: {m: v[m] for m in ("reward", "held", "success")}
                   for k, v in base["judge"].items()}  # fmt: skip
    verdict = compare.judge(own, baselines_j, mass)
    # per episode, so two trainers' final policies pair on the same episodes
    per_episode = {k: np.asarray(own[k]).round(4).tolist() for k in ("reward", "held")}
    return {"curve": curve, "final": verdict, "per_episode": per_episode,
            "judge_s": time.perf_counter() - t0}  # fmt: skip


# ---- one run ------------------------------------------------------------------------------------
def run_name(trainer: str, setting: str, seed: int) -> str:
    return f"{trainer}-{setting}-s{seed}"


def versions() -> dict:
    out = {"python": platform.python_version()}
    for mod in ("jax", "jaxlib", "mujoco", "numpy", "torch", "stable_baselines3", "sbx",
                "rejax", "gymnax", "brax", "flax", "optax", "gymnasium"):  # fmt: skip
        try:
            out[mod] = importlib.import_module(mod).__version__
        except (ImportError, AttributeError):
            pass
    return out


def train(
    trainer: str, setting: str, seed: int, budget: float, out: Path = OUT, engine: str = "mujoco"
) -> dict:
    from _peers_trainers import LIBRARY, TRAINERS

    if setting == "sb3_loop" and trainer != "vicjax_td3":
        raise SystemExit("sb3_loop is vicjax TD3 run with SB3 TD3's suited loop")
    dest = out / "runs" / run_name(trainer, setting, seed)
    dest.mkdir(parents=True, exist_ok=True)
    importlib.import_module(LIBRARY[trainer])  # the library's import is not the trainer's time
    clock = Clock(budget)
    trained = TRAINERS[trainer](setting, seed, clock, engine=engine)
    wall = clock.elapsed()
    last = clock.snapshots[-1]
    print(f"{run_name(trainer, setting, seed)}: {last['env_steps']} env steps in "
          f"{last['wall_s']:.0f} s ({wall:.0f} s in all), judging", flush=True)  # fmt: skip
    judged = judge_run(trained, clock, out, engine)
    leaves = jax.tree.leaves(last["params"])
    np.savez(dest / "policy.npz", *[np.asarray(x) for x in leaves])
    record = {
        "trainer": trainer,
        "setting": setting,
        "seed": seed,
        "budget_s": budget,
        "train_wall_s": wall,
        "final_wall_s": last["wall_s"],
        "env_steps": last["env_steps"],
        "env_steps_per_s": last["env_steps"] / max(last["wall_s"], 1e-9),
        "looks": clock.looks,
        "info": trained.info,
        "engine": engine,
        "machine": machine(),
        "date": date.today().isoformat(),
        "versions": versions(),
        "command": f"python benchmarks/peers.py train {trainer} {setting} {seed} "
        f"--budget {budget:g}" + ("" if engine == "mujoco" else f" --engine {engine}"),
        **judged,
    }
    (dest / "run.json").write_text(json.dumps(record, indent=1) + "\n")
    g = judged["final"]
    print(
        f"  return {g['learned']['reward']:.1f}, held {g['learned']['held']:.3f}; vs best "
        f"constant {g['gain']['best_constant']['reward']['all']['mean']:+.1f}",
        flush=True,
    )
    return record


def cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo; else the platform's word): runs pool their
    wall-clock figures only within one model."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    dev = jax.devices()[0]
    if dev.platform == "gpu":
        return f"{dev.device_kind}, {os.cpu_count()} CPU cores ({cpu_model()})"
    return f"{os.cpu_count()}-core CPU ({cpu_model()})"


def runs(budget: float):
    for trainer in ORDER:
        for setting in ("suited", "defaults"):
            for seed in SEEDS[setting]:
                yield trainer, setting, seed


def run_all(budget: float, pause_file: str | None, only: list[str] | None) -> None:
    for trainer, setting, seed in runs(budget):
        if only and trainer not in only:
            continue
        dest = OUT / "runs" / run_name(trainer, setting, seed) / "run.json"
        if dest.exists():
            continue
        while pause_file and Path(pause_file).exists():
            time.sleep(10)
        cmd = [sys.executable, __file__, "train", trainer, setting, str(seed),
               "--budget", str(budget)]  # fmt: skip
        print(" ".join(cmd[1:]), flush=True)
        subprocess.run(cmd, check=False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("baselines")
    b.add_argument("--engine", default="mujoco", choices=("mujoco", "mjx"))
    b.add_argument("--out", type=Path, default=OUT)
    t = sub.add_parser("train")
    t.add_argument("trainer")
    t.add_argument("setting", choices=("defaults", "suited", "gpu", "sb3_loop"))
    t.add_argument("seed", type=int)
    t.add_argument("--budget", type=float, default=BUDGET_S)
    t.add_argument("--out", type=Path, default=OUT, help="(a pilot's, or the GPU's, folder)")
    t.add_argument("--engine", default="mujoco", choices=("mujoco", "mjx"))
    a = sub.add_parser("all")
    a.add_argument("--budget", type=float, default=BUDGET_S)
    a.add_argument("--pause-file")
    a.add_argument("--only", nargs="*")
    r = sub.add_parser("report")
    r.add_argument("--out", type=Path, default=OUT, help="(results/peers_mjx for the GPU's)")
    args = ap.parse_args(argv)
    if args.cmd == "baselines":
        res = baselines(args.engine)
        args.out.mkdir(parents=True, exist_ok=True)
        js = {part: {b: ({k: v.tolist() for k, v in o.items()} if isinstance(o, dict) else o)
                     for b, o in r.items()} for part, r in res.items()}  # fmt: skip
        js["command"] = "python benchmarks/peers.py baselines" + (
            "" if args.engine == "mujoco" else f" --engine {args.engine}"
        )
        js["date"], js["engine"], js["machine"] = date.today().isoformat(), args.engine, machine()
        (args.out / "baselines.json").write_text(json.dumps(js) + "\n")
        for part, r in res.items():
            print(part, {b: round(float(o["reward"].mean()), 3) for b, o in r.items()
                         if isinstance(o, dict)})  # fmt: skip
        return 0
    if args.cmd == "train":
        train(args.trainer, args.setting, args.seed, args.budget, args.out, args.engine)
        return 0
    if args.cmd == "all":
        run_all(args.budget, args.pause_file, args.only)
        from _peers_report import report

        report(OUT)
        return 0
    if args.cmd == "report":
        from _peers_report import report

        report(args.out)
        return 0
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
