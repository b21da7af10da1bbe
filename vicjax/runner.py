"""The host side of training, shared by every command-line job and benchmark.

Owns: the jitted programs of a trainer (one run, or a sweep's members vmapped in one program,
either spread over devices, those of several processes too), their ahead-of-time compilation,
the one chunk loop, the greedy evaluation in rounds (it reads only the actor, never the replay
buffer), the per-chunk metric row and the `eval.json` report, the devices a config asks for,
and `restore(run_dir)`, the one checkpoint loader (a whole training state to resume, or the
policy alone). Whatever comes back to the host comes through `vicjax.distributed.host`, so
every process holds the whole result (process 0 writes it).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import itertools
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import distributed, parallel, stats
from vicjax.env.engines import engine_class
from vicjax.env.tasks import task_class
from vicjax.td3 import td3_init
from vicjax.trainer import (
    BIN_NAMES,
    MASS_BINS,
    ChunkStats,
    EpisodeSums,
    Hyper,
    Policy,
    Trainer,
    TrainSpec,
    TrainState,
    make_trainer,
    mass_bins,
)

METRIC_COLUMNS = (
    "chunk",
    "iteration",
    "env_steps",
    "wall_s",
    "env_steps_per_s",
    "episodes",
    "episode_reward",
    "success_rate",
    "dist_x",
    "dist_y",
    "dist_z",
    "final_distance_m",
    "dropped_rate",
    "diverged_rate",
    *(f"success_{b}" for b in BIN_NAMES),
    "held_rate",
    *(f"held_{b}" for b in BIN_NAMES),
    "overshoot_m",
    "settle_steps",
    "critic_loss",
    "actor_loss",
    "q_mean",
)
CHECKPOINT = Path("checkpoints") / "last.npz"


# ---- statistics -------------------------------------------------------------------------------
def summarise(stats: ChunkStats | EpisodeSums) -> dict[str, float]:
    """Means over the episodes (and updates) that a chunk's or an evaluation's sums counted;
    NaN where none. The actor loss is a mean over the delayed actor updates only."""
    s = jax.device_get(stats)
    e = s.episodes if isinstance(s, ChunkStats) else s
    n = float(e.episodes)

    def mean(x, count):
        return float(x) / float(count) if float(count) > 0 else float("nan")

    out = {
        "episodes": n,
        "episode_reward": mean(e.returns, n),
        "success_rate": mean(e.successes, n),
        "dist_x": mean(e.final_dist[0], n),
        "dist_y": mean(e.final_dist[1], n),
        "dist_z": mean(e.final_dist[2], n),
        "final_distance_m": mean(e.final_norm, n),
        "dropped_rate": mean(e.dropped, n),
        "diverged_rate": mean(e.diverged, n),
    }
    for i, name in enumerate(BIN_NAMES):
        out[f"success_{name}"] = mean(e.bin_successes[i], e.bin_episodes[i])
    out["held_rate"] = mean(e.held, n)
    for i, name in enumerate(BIN_NAMES):
        out[f"held_{name}"] = mean(e.bin_held[i], e.bin_episodes[i])
    out["overshoot_m"] = mean(e.overshoot, n)
    out["settle_steps"] = mean(e.settle_steps, e.held)
    if isinstance(s, ChunkStats):
        u = s.learner
        out["critic_loss"] = mean(u.critic_loss, u.updates)
        out["actor_loss"] = mean(u.actor_loss, u.actor_updates)
        out["q_mean"] = mean(u.q_mean, u.updates)
    return out


def member(tree, i: int):
    """Member i of a stacked (vmapped) pytree."""
    return jax.tree.map(lambda x: x[i], tree)


def chunk_row(stats: ChunkStats, *, chunk: int, iteration: int, spec: TrainSpec, wall_s, seconds):
    row = summarise(stats)
    row.update(
        chunk=chunk,
        iteration=iteration,
        env_steps=iteration * spec.num_envs,
        wall_s=wall_s,
        env_steps_per_s=spec.chunk * spec.num_envs / seconds,
    )
    return row


def eval_report(sums: EpisodeSums, env) -> dict:
    """The `eval.json` fields of an evaluation under the config's [env] section `env`: the
    physics engine, the thesis's success (within the radius at some step) and the stricter held
    success, overall and by the mass bins that overlap the run's mass range; overshoot,
    settling, final distance, reward, dropped and diverged."""
    s = summarise(sums)
    lo, hi = env.mass_range
    bins = [
        name
        for name, (blo, bhi) in zip(BIN_NAMES, MASS_BINS, strict=True)
        if lo <= bhi and hi >= blo and math.isfinite(s[f"success_{name}"])
    ]
    return {
        "engine": env.engine,
        "episodes": int(s["episodes"]),
        "success_rate": s["success_rate"],
        "success_by_mass": {name: s[f"success_{name}"] for name in bins},
        "held_rate": s["held_rate"],
        "held_by_mass": {name: s[f"held_{name}"] for name in bins},
        "overshoot_m": s["overshoot_m"],
        "settle_steps": s["settle_steps"],
        "final_distance_m": s["final_distance_m"],
        "final_distance_axes_m": [s["dist_x"], s["dist_y"], s["dist_z"]],
        "episode_reward": s["episode_reward"],
        "dropped_rate": s["dropped_rate"],
        "diverged_rate": s["diverged_rate"],
    }


# ---- programs ---------------------------------------------------------------------------------
class Programs:
    """The jitted entry points of one trainer: init, chunk (its input donated) and evaluate.
    members=True vmaps them over a leading member axis (a sweep: keys and Hyper stacked, one
    program for all members); `sharding` spreads that axis (or, for one run, the environment
    batch, see `place`) over devices."""

    def __init__(self, trainer: Trainer, members: bool = False, sharding=None):
        self.trainer = trainer
        self.members = members
        self.sharding = sharding
        self.compile_s = None
        self._compiled = {}
        init, chunk, evaluate = trainer.init, trainer.chunk, trainer.evaluate
        out = {}
        if members:
            init, chunk, evaluate = jax.vmap(init), jax.vmap(chunk), jax.vmap(evaluate)
            if sharding is not None:
                # members are independent: each device trains its own share
                init = parallel.split(init, sharding, 2)
                chunk = parallel.split(chunk, sharding, 2)
                evaluate = parallel.split(evaluate, sharding, 4)
                out = {"out_shardings": sharding}
        self.init = jax.jit(init, **out)
        self.chunk = jax.jit(chunk, donate_argnums=0, **out)
        self.evaluate = jax.jit(evaluate, **out)

    @property
    def spec(self) -> TrainSpec:
        return self.trainer.spec

    def policy_program(self, act):
        """`Trainer.evaluate_policy` for the policy function `act(params, obs) -> action`,
        jitted once per function (one run's programs only)."""
        if self.members:
            raise ValueError("another policy is evaluated on one run's programs, not a sweep's")
        cache = self.__dict__.setdefault("_policy_programs", {})
        if act not in cache:
            cache[act] = jax.jit(functools.partial(self.trainer.evaluate_policy, act))
        return cache[act]

    def put(self, tree):
        """Host values (a sweep's stacked inputs) on the programs' member sharding, as every
        process holds them; unchanged without one or for one run."""
        if self.sharding is None or not self.members:
            return tree
        return jax.device_put(tree, self.sharding)

    def layout(self, ts: TrainState):
        """The shardings of a training state (a pytree like `ts`), or None without a mesh: a
        sweep's members all split; a single run's environments split, its learner
        replicated."""
        split = self.sharding
        if split is None:
            return None
        if self.members:
            return jax.tree.map(lambda _: split, ts)
        rep = parallel.replicated(split.mesh)
        learner = jax.tree.map(lambda _: rep, ts._replace(env=None))
        return learner._replace(env=jax.tree.map(lambda _: split, ts.env))

    def place(self, ts: TrainState) -> TrainState:
        """A single run's state laid out over its mesh (unchanged without a mesh, and for
        sweeps, whose outputs are placed)."""
        if self.sharding is None or self.members:
            return ts
        return jax.device_put(ts, self.layout(ts))

    def compile(self, key, hyper: Hyper) -> Programs:
        """These programs compiled ahead of time for (key, hyper)'s shapes (no execution),
        once per shapes; `compile_s` says how long it took. Threads can compile several at
        once (compilation is CPU work)."""
        sig = (jax.tree.structure((key, hyper)),) + tuple(
            (jnp.shape(x), jnp.result_type(x)) for x in jax.tree.leaves((key, hyper))
        )
        if sig not in self._compiled:
            self._compiled[sig] = self._compile(key, hyper)
        return self._compiled[sig]

    def _compile(self, key, hyper: Hyper) -> Programs:
        t0 = time.perf_counter()
        ts = jax.eval_shape(self.init, key, hyper)
        if self.sharding is not None:
            ts = jax.tree.map(
                lambda x, s: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=s),
                ts, self.layout(ts),
            )  # fmt: skip
        new = object.__new__(Programs)
        new.__dict__.update(self.__dict__)
        new.init = self.init.lower(key, hyper).compile()
        new.chunk = self.chunk.lower(ts, hyper).compile()
        pol = Policy.of(Policy.LEARNED, act_dim=self.spec.td3.act_dim)
        if self.members:
            pol = jax.tree.map(lambda x: jnp.broadcast_to(x, (key.shape[0], *x.shape)), pol)
        new.evaluate = self.evaluate.lower(ts.td3.actor, key, hyper, pol).compile()
        new.compile_s = time.perf_counter() - t0
        return new


_PROGRAMS: dict = {}


def programs(spec: TrainSpec, devices: int = 1) -> Programs:
    """One run's programs for `spec` spread over `devices` (train.devices), made once per
    process: runs with equal specs (a test suite's, an evaluation after training) share them."""
    key = (spec, devices)
    if key not in _PROGRAMS:
        m = device_mesh(spec, devices)
        trainer = make_trainer(spec, batch_sharding=None if m is None else parallel.leading(m))
        _PROGRAMS[key] = Programs(trainer, sharding=None if m is None else parallel.leading(m))
    return _PROGRAMS[key]


def member_programs(spec: TrainSpec, devices: list) -> Programs:
    """A sweep group's programs for `spec`: its members vmapped in one program, spread over
    `devices` (from `devices_for`) when there are several. Made once per process, as one
    run's are: sweeps of equal specs (a test suite's, a notebook's second sweep) share their
    compiled programs instead of compiling them again."""
    key = ("members", spec, tuple(devices))
    if key not in _PROGRAMS:
        split = parallel.leading(parallel.mesh(devices, "members")) if len(devices) > 1 else None
        trainer = make_trainer(spec)
        _PROGRAMS[key] = Programs(trainer, members=True, sharding=split)
    return _PROGRAMS[key]


def devices_for(spec: TrainSpec, devices: int) -> list:
    """The devices `train.devices` asks for (every process's, after
    `distributed.initialize`); refuses what the machine or the engine cannot meet (a
    ConfigError naming the field): an engine declares how many devices one process may give
    it (`Engine.devices_per_process`; C MuJoCo's one pool of host models takes one)."""
    try:
        found = parallel.resolve(devices)
    except parallel.DeviceError as err:
        raise vcfg.ConfigError(str(err)) from None
    per_process = max(collections.Counter(d.process_index for d in found).values())
    most = engine_class(spec.env.engine).devices_per_process
    if most is not None and per_process > most:
        per = "one device" if most == 1 else f"{most} devices"
        raise vcfg.ConfigError(
            f"train.devices = {devices} takes {per_process} devices of one process, but "
            f"env.engine = {spec.env.engine!r} takes {per} per process (it steps a process's "
            f"worlds on that host's CPU threads; start one process per device: --num-processes)"
        )
    return found


def device_mesh(spec: TrainSpec, devices: int):
    """The mesh `train.devices` asks for, or None for one device; refuses what the machine,
    the engine or the batch sizes cannot meet (a ConfigError naming the field)."""
    found = devices_for(spec, devices)
    if len(found) == 1:
        return None
    n = len(found)
    for field, v in (("env.num_envs", spec.num_envs), ("td3.batch_size", spec.batch_size)):
        if v % n:
            raise vcfg.ConfigError(
                f"{field} ({v}) must be a multiple of the {n} devices of train.devices"
            )
    return parallel.mesh(found, "envs")


# ---- the chunk loop and evaluation -------------------------------------------------------------
class Chunk(NamedTuple):
    index: int
    state: TrainState
    stats: ChunkStats
    seconds: float  # this chunk's wall time (the first includes compilation unless AOT)


def chunks(progs: Programs, ts: TrainState, hyper: Hyper, start: int, stop: int) -> Iterator[Chunk]:
    """The one chunk loop: runs chunks start..stop-1 and yields each when its statistics are
    on the host (the caller logs, checkpoints and evaluates between chunks)."""
    for c in range(start, stop):
        distributed.sync("chunk")  # its collectives wait only 30 s for a process that lags
        t0 = time.perf_counter()
        ts, stats = progs.chunk(ts, hyper)
        stats = distributed.host(stats)
        yield Chunk(c, ts, stats, time.perf_counter() - t0)


def n_chunks(spec: TrainSpec, iterations: int) -> int:
    return math.ceil(iterations / spec.chunk)


def policy(progs: Programs, kind: int, action=None, members: int | None = None) -> Policy:
    """An evaluation Policy for these programs (stacked per member for a sweep)."""
    p = Policy.of(kind, action, progs.spec.td3.act_dim)
    if progs.members:
        p = jax.tree.map(lambda x: jnp.broadcast_to(x, (members, *x.shape)), p)
    return p


def policy_rounds(progs: Programs, act, params, hyper: Hyper, key, n: int, per_round=False):
    """`rounds` for another policy, `act(params, obs) -> action` (one run's programs): the same
    episodes as `rounds` gives vicjax's own policies for the same key. per_round=True: `params`
    is a sequence, round r's parameters its r-th (a policy that differs per episode)."""
    fn = progs.policy_program(act)
    keys = jax.random.split(key, math.ceil(n / progs.spec.num_envs))
    if per_round and len(params) != len(keys):
        raise ValueError(f"{len(params)} rounds of parameters for {len(keys)} rounds")
    out = []
    for r, k in enumerate(keys):
        distributed.sync("evaluate")
        out.append(distributed.host(fn(params[r] if per_round else params, k, hyper)))
    return out


def rounds(progs: Programs, actor, hyper: Hyper, key, n: int, pol: Policy | None = None):
    """`pol`'s evaluations (default the learned greedy policy) from fresh resets, in rounds of
    num_envs until at least `n` episodes are counted, each on the host; the same key gives
    every policy the same episodes. For a sweep, `key` is one key per member."""
    count = math.ceil(n / progs.spec.num_envs)
    key = distributed.host(key)  # split here (keys are small), placed with the programs' sharding
    if progs.members:
        keys = jax.vmap(lambda k: jax.random.split(k, count), out_axes=1)(key)
        members = key.shape[0]
    else:
        keys = jax.random.split(key, count)
        members = None
    if pol is None:
        pol = policy(progs, Policy.LEARNED, members=members)
    actor, hyper, pol = progs.put((actor, hyper, pol))
    out = []
    for k in keys:
        distributed.sync("evaluate")
        out.append(distributed.host(progs.evaluate(actor, progs.put(k), hyper, pol)))
    return out


def episodes(progs: Programs, actor, hyper: Hyper, key, n: int, pol: Policy | None = None):
    """(EpisodeSums, each episode's end metrics) of `rounds`: the end metrics are
    concatenated along the episode axis (after the member axis of a sweep)."""
    return summed(progs, rounds(progs, actor, hyper, key, n, pol))


def summed(progs: Programs, evs) -> tuple:
    """(EpisodeSums, end metrics) of evaluation rounds (`rounds`), as `episodes` returns."""
    total = jax.tree.map(lambda *xs: sum(xs[1:], xs[0]), *[ev.sums for ev in evs])
    axis = 1 if progs.members else 0
    return total, jax.tree.map(lambda *xs: np.concatenate(xs, axis=axis), *[ev.end for ev in evs])


def evaluate(progs: Programs, actor, hyper: Hyper, key, n: int) -> EpisodeSums:
    """The learned greedy policy's episodes (see `episodes`), summed."""
    return episodes(progs, actor, hyper, key, n)[0]


def baselines(progs: Programs, actor, hyper: Hyper, key, n: int, grid: int) -> dict:
    """The learned policy against the baselines on the same episodes: uniform random actions,
    the exploring policy (the actor with the training's noise) and the best constant action
    (a constant stiffness per axis) on a grid of `grid` values per axis over [-1, 1], best by
    the thesis's success rate (ties: held rate, then reward; the precision lift: by return
    alone). A sweep of the precision lift uses `vicjax.compare` instead (one set of episodes
    for all members, the per-mass oracle). "Learning gain" = learned - best constant per
    episode, mean with a 95% CI, for success, held and reward. For a sweep every value is a
    list over members."""
    members = key.shape[0] if progs.members else None
    learned = stats.outcomes(episodes(progs, actor, hyper, key, n)[1])
    rnd = stats.outcomes(episodes(progs, actor, hyper, key, n, policy(progs, 2, None, members))[1])
    # the behaviour policy the training collected with: a greedy policy that does worse than
    # it has a reason to find (issue 14's approach: greedy 0.33 against exploring 0.98)
    explore = episodes(progs, actor, hyper, key, n, policy(progs, Policy.EXPLORE, None, members))
    exploring = stats.outcomes(explore[1])
    values = np.linspace(-1.0, 1.0, grid)
    # the task's own metric first: the precision lift is judged by its return (which pays for
    # holding and for stiffness), the thesis's tasks by success, then held, then return
    order = task_class(progs.spec.env.phase, progs.spec.env.task).judged_by
    best, best_score, best_action = None, None, None
    for a in itertools.product(values, repeat=progs.spec.td3.act_dim):
        out = stats.outcomes(episodes(progs, actor, hyper, key, n, policy(progs, 1, a, members))[1])
        score = np.stack([out[k].mean(-1) for k in order])
        if best is None:
            best, best_score = out, score
            best_action = np.broadcast_to(np.asarray(a), score.shape[1:] + (len(a),)).copy()
            continue
        better = _lexi_greater(score, best_score)
        best = {k: np.where(better[..., None], out[k], best[k]) for k in out}
        best_score = np.where(better, score, best_score)
        best_action = np.where(better[..., None], np.asarray(a), best_action)

    def rates(o):
        return {k: o[k].mean(-1).tolist() for k in o}

    law = hyper.env.law
    lo, hi = np.asarray(law.k_low), np.asarray(law.k_high)
    k_best = lo[..., None] + 0.5 * (best_action + 1.0) * (hi - lo)[..., None]
    return {
        "episodes": int(learned["success"].shape[-1]),
        "learned": rates(learned),
        "random": rates(rnd),
        "best_constant": {
            **rates(best),
            "action": best_action.tolist(),
            "stiffness_n_per_m": k_best.tolist(),
            "grid_per_axis": grid,
        },
        "learning_gain": {k: stats.paired_gain(learned[k], best[k]) for k in learned},
        "exploring": rates(exploring),
        "greedy_minus_exploring": {k: stats.paired_gain(learned[k], exploring[k]) for k in learned},
    }


SIDE_BY_SIDE = ("success", "held", "final_distance_m", "dist_x", "dist_y", "dist_z", "reward")


def _episode_table(end) -> dict[str, np.ndarray]:
    """Per-episode values of SIDE_BY_SIDE and the mass (one evaluation, episodes on axis 0)."""
    dist = np.asarray(end.dist, np.float64)
    return {
        **stats.outcomes(end),
        "final_distance_m": np.linalg.norm(dist, axis=-1),
        "dist_x": dist[..., 0],
        "dist_y": dist[..., 1],
        "dist_z": dist[..., 2],
        "mass": np.asarray(end.mass, np.float64),
    }


def side_by_side(ends: dict) -> dict:
    """One policy's evaluations on the same episodes under several settings (e.g. two physics
    engines), `ends` = {name: each episode's end metrics} with the reference first: for each,
    success, held success, final distance and its per-axis errors and return, overall and per
    mass bin; for each other, its paired per-episode difference from the reference (mean and
    95% CI), overall and per mass bin. ValueError when the episodes' masses differ (they are not
    the same episodes)."""
    names = list(ends)
    rows = {n: _episode_table(e) for n, e in ends.items()}
    mass = rows[names[0]]["mass"]
    for n in names[1:]:
        if not np.array_equal(rows[n]["mass"], mass):
            raise ValueError(f"{n!r} was not evaluated on {names[0]!r}'s episodes (masses differ)")
    bins = np.asarray(mass_bins(mass))
    used = [(b, name) for b, name in enumerate(BIN_NAMES) if bins[:, b].any()]

    def means(r, sel):
        return {k: float(r[k][sel].mean()) for k in SIDE_BY_SIDE}

    def diffs(r, ref, sel):
        return {k: stats.paired_gain(r[k][sel], ref[k][sel]) for k in SIDE_BY_SIDE}

    every = np.ones(mass.shape, bool)
    out = {"episodes": int(mass.shape[0]), "reference": names[0], "settings": {}}
    for n in names:
        r = rows[n]
        entry = {**means(r, every), "by_mass": {b: means(r, bins[:, i]) for i, b in used}}
        if n != names[0]:
            ref = rows[names[0]]
            entry["minus_reference"] = {
                **diffs(r, ref, every),
                "by_mass": {b: diffs(r, ref, bins[:, i]) for i, b in used},
            }
        out["settings"][n] = entry
    return out


def side_by_side_table(result: dict) -> str:
    """`side_by_side`'s result as a Markdown table: a row per setting and mass bin."""
    head = "| setting | masses | success | held | final dist (mm) | x / y / z error (mm) |"
    lines = [head, "|---|---|---|---|---|---|"]
    for n, e in result["settings"].items():
        for label, v in [("all", e), *e["by_mass"].items()]:
            mm = [1e3 * v[k] for k in ("dist_x", "dist_y", "dist_z")]
            lines.append(
                f"| {n} | {label} | {v['success']:.3f} | {v['held']:.3f} | "
                f"{1e3 * v['final_distance_m']:.1f} | {mm[0]:.1f} / {mm[1]:.1f} / {mm[2]:.1f} |"
            )
    for n, e in result["settings"].items():
        d = e.get("minus_reference")
        if d is None:
            continue
        for label, v in [("all", d), *d["by_mass"].items()]:
            parts = []
            for k, scale, unit in (
                ("success", 1, ""),
                ("held", 1, ""),
                ("final_distance_m", 1e3, " mm"),
            ):
                lo, hi = (scale * x for x in (v[k]["ci95"][0], v[k]["ci95"][1]))
                parts.append(f"{k} {scale * v[k]['mean']:+.3f}{unit} [{lo:+.3f}, {hi:+.3f}]")
            lines.append(f"{n} - {result['reference']} ({label}): " + "; ".join(parts))
    return "\n".join(lines)


def _lexi_greater(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a > b lexicographically along the first axis (per member for the rest)."""
    greater = np.zeros(a.shape[1:], bool)
    decided = np.zeros(a.shape[1:], bool)
    for i in range(a.shape[0]):
        greater |= ~decided & (a[i] > b[i])
        decided |= a[i] != b[i]
    return greater


def run_keys(seed: int):
    """(init key, evaluation key) of a run's seed: the same split everywhere."""
    k_init, k_eval = jax.random.split(jax.random.PRNGKey(seed))
    return k_init, k_eval


# ---- restoring a run ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Restored:
    config: vcfg.Config
    checkpoint: Path
    meta: dict
    actor: Any  # the policy's parameters
    state: TrainState | None = None  # the whole training state (whole=True)


def checkpoint_path(run_dir: Path) -> Path:
    return Path(run_dir) / CHECKPOINT


def save_policy(run_dir, cfg: vcfg.Config, actor, meta: dict) -> Path:
    """A run folder that holds a policy alone: the resolved `config.toml` and a checkpoint with
    only the actor's parameters (under the training state's own names, `td3.actor.*`), which
    `restore(run_dir)` and so `python -m vicjax.evaluate` read as they read a training run's.
    `meta` needs the "iteration" the policy was trained for. A sweep saves each member's."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.toml").write_text(vcfg.to_toml(cfg))
    path = checkpoint_path(run_dir)
    ckpt.save(path, {"td3": {"actor": actor}}, meta)
    return path


def restore(run_dir, checkpoint=None, *, whole: bool = False) -> Restored:
    """A run folder's config and checkpoint (default its last): the policy alone, or with
    whole=True the entire training state to continue from. ConfigError / CheckpointError
    name what is wrong."""
    run_dir = Path(run_dir)
    cfg = vcfg.load(run_dir / "config.toml")
    path = Path(checkpoint) if checkpoint else checkpoint_path(run_dir)
    spec, hyper = cfg.spec(), cfg.hyper()
    k_init, _ = run_keys(cfg.train.seed)
    if whole:
        template = jax.eval_shape(programs(spec, cfg.train.devices).init, k_init, hyper)
        ts, meta = ckpt.load(path, template)
        ts = jax.tree.map(jnp.asarray, ts)
        return Restored(cfg, path, meta, ts.td3.actor, ts)
    template = jax.eval_shape(lambda k: td3_init(k, spec.td3).actor, k_init)
    actor, meta = ckpt.load(path, template, prefix="td3.actor")
    return Restored(cfg, path, meta, jax.tree.map(jnp.asarray, actor))
