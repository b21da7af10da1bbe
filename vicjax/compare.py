"""The value of a learned, varying stiffness, measured: every policy on one set of episodes.

Owns the precision lift's comparison (issue 13). On ONE set of episodes (the same masses,
starts and goals for every policy, drawn from one key) it evaluates:

- each member's learned greedy policy (vic, or pd: whatever the member trained);
- every constant stiffness of a grid under the `vic` law (the model-based impedance law with a
  constant action): K_x = K_y on `levels` values and K_z on `levels` values over the member's
  k_range (its non-negative half under the thesis code's law), `levels`^2 constants in all
  (gravity acts along z alone, so the horizontal axes share a stiffness);
- the thesis's `fixed` controller (K = k_fixed on every axis) and uniform random actions.

From these it derives, on the task's own metric (the episode return, which the learner
maximises):
- the best constant: the one constant with the highest mean return over the whole mass range;
- the per-mass oracle: for each mass bin of ORACLE_BIN_KG, the constant with the highest mean
  return in that bin (a constant chosen knowing the mass to 0.25 kg: an upper bound for any
  constant stiffness);
and, per member, the paired per-episode gain of the learned policy over each of them (mean and
95% CI), overall and per mass bin, with the learned stiffness per mass bin and against time.

Constants do not depend on a member's training, so the grid is spread over the program's
member slots (slot i evaluates constant i, i + M, ...): a sweep of M members pays for
levels^2 / M evaluation rounds, not levels^2 per member. That needs every member's
environment to be the same apart from the controller (checked: `ValueError` naming the field).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import distributed, rollouts, runner, search, stats
from vicjax import dynamics as dyn
from vicjax.env import UR5Env
from vicjax.programs import Programs
from vicjax.stats import paired_gain
from vicjax.trainer import BIN_NAMES, MASS_BINS, Hyper, Policy, mass_bins

ORACLE_BIN_KG = 0.25


def check_shared_env(hyper: Hyper, members: int) -> None:
    """Every member's environment parameters equal member 0's, the controller apart."""
    ref = runner.member(hyper.env, 0)._replace(controller=0)
    for i in range(1, members):
        env = runner.member(hyper.env, i)._replace(controller=0)
        paths = jax.tree_util.tree_flatten_with_path(env)[0]
        for (path, a), b in zip(paths, jax.tree.leaves(ref), strict=True):
            if not np.array_equal(np.asarray(a), np.asarray(b)):
                name = jax.tree_util.keystr(path)
                raise ValueError(
                    f"the comparison puts every member on the same episodes and needs equal "
                    f"environments apart from env.controller; member {i} differs in {name}"
                )


def _k_span(spec, hyper, member=None) -> tuple[float, float]:
    """vic's K at action -1 and +1, N/m per axis: the text law's k_range; the thesis_code
    law's [k_floor k_high, k_high] per cm (the code's own K = k_high a on [-k_high, k_high]).
    `member` picks one slot of a hyper stacked over member slots."""

    def one(x):
        x = np.asarray(x, np.float64)
        return float(x if member is None else x.reshape(-1)[member])

    if spec.env.law == "thesis_code":
        c = hyper.env.code
        hi = one(c.k_high) * dyn.CM_PER_M
        return one(c.k_floor) * hi, hi
    return one(hyper.env.law.k_low), one(hyper.env.law.k_high)


def _stiffness(spec, hyper, actions) -> np.ndarray:
    """vic's K (N/m, float64) of constant actions (member 0's range): the env's map, written
    so that the code's symmetric range gives k_high a exactly (-1 + (a + 1) is a for the
    float32 actions of a grid)."""
    lo, hi = _k_span(spec, hyper, 0)
    a = np.clip(np.asarray(actions, np.float64), -1.0, 1.0)
    if spec.env.law == "thesis_code":
        floor = lo / hi
        return hi * (floor + 0.5 * (a + 1.0) * (1.0 - floor))
    return np.asarray(dyn.action_to_stiffness(actions, np.float32(lo), np.float32(hi)))


def _lowest_action(spec, hyper) -> float:
    """Where a constant grid starts: the text law's whole range (-1); under the thesis_code
    law the action of K = 0, or of the range's floor when it is above 0 (the code's K = k a
    is negative for a < 0)."""
    if spec.env.law != "thesis_code":
        return -1.0
    lo, hi = _k_span(spec, hyper, 0)
    return float(dyn.stiffness_to_action(max(lo, 0.0), lo, hi))


def grid_actions(levels: int, low: float = -1.0) -> np.ndarray:
    """(levels^2, 3) constant actions: K_x = K_y on `levels` values, K_z on `levels`, over
    [low, 1] (`_lowest_action`)."""
    v = np.linspace(low, 1.0, levels)
    return np.array([[a, a, z] for a in v for z in v], np.float32)


def _rounds(progs: Programs, actor, hyper: Hyper, key, n: int, pol: Policy):
    """(end metrics, stiffness (M, T, E, 3), live (M, T, E)) of `rollouts.rounds`, episodes
    concatenated after the member axis."""
    evs = rollouts.rounds(progs, actor, hyper, key, n, pol)
    end = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *[ev.end for ev in evs])
    k = np.concatenate([np.asarray(ev.frames.stiffness) for ev in evs], axis=2)
    return end, k, np.concatenate([np.asarray(ev.live) for ev in evs], axis=2)


def compare(progs: Programs, actor, hyper: Hyper, key, n: int, levels: int) -> dict:
    """Every policy of the module docstring on the episodes of `key` (one PRNG key, shared by
    every member slot of the member-vmapped `progs`). JSON-ready dict; arrays are per member
    where a member axis is named."""
    if not progs.members:
        raise ValueError("compare needs a member-vmapped program (a sweep group)")
    m = jax.tree.leaves(hyper)[0].shape[0]
    hyper = distributed.host(hyper)  # (spread over devices or processes: the host's values)
    check_shared_env(hyper, m)
    shared = jnp.broadcast_to(key, (m, *key.shape))
    act_dim = progs.spec.td3.act_dim

    def pols(kind, actions):
        return Policy(jnp.full((m,), kind, jnp.int32), jnp.asarray(actions, jnp.float32))

    learned_end, learned_k, live = _rounds(
        progs, actor, hyper, shared, n, pols(Policy.LEARNED, np.zeros((m, act_dim)))
    )
    learned = stats.outcomes(learned_end)
    mass = np.asarray(learned_end.mass[0], np.float64)  # the same episodes in every slot

    # the rest run under member 0's environment with a per-slot controller
    ref = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x)[0], np.shape(x)), hyper)
    vic, fixed = dyn.CONTROLLERS.index("vic"), dyn.CONTROLLERS.index("fixed")
    actions = grid_actions(levels, _lowest_action(progs.spec, hyper))
    jobs = [(vic, Policy.CONSTANT, a) for a in actions]
    jobs += [(fixed, Policy.CONSTANT, np.zeros(act_dim)), (vic, Policy.RANDOM, np.zeros(act_dim))]
    results = []
    for start in range(0, len(jobs), m):
        batch = jobs[start : start + m]
        batch = batch + [batch[-1]] * (m - len(batch))  # idle slots repeat the last job
        ctrl = np.asarray([j[0] for j in batch], np.int32)
        h = ref._replace(env=ref.env._replace(controller=ctrl))
        pol = Policy(
            np.asarray([j[1] for j in batch], np.int32),
            np.asarray(np.stack([j[2] for j in batch]), np.float32),
        )
        end, _, _ = _rounds(progs, actor, h, shared, n, pol)
        out = stats.outcomes(end)
        results += [{k: v[i] for k, v in out.items()} for i in range(m)]
    grid = {k: np.stack([r[k] for r in results[: len(actions)]]) for k in learned}  # (A, E)
    fixed_out, random_out = results[len(actions)], results[len(actions) + 1]

    # the best constant over the range, and the oracle per fine mass bin, by mean return
    best = int(grid["reward"].mean(1).argmax())
    best_out = {k: v[best] for k, v in grid.items()}
    edges, fine = fine_mass_bins(mass)
    oracle_idx = np.zeros(len(mass), int)
    oracle_bins = []
    for b in range(len(edges) - 1):
        sel = fine == b
        if sel.any():
            i = int(grid["reward"][:, sel].mean(1).argmax())
            oracle_idx[sel] = i
            oracle_bins.append({"mass_kg": [float(edges[b]), float(edges[b + 1])], "constant": i})
    oracle_out = {k: v[oracle_idx, np.arange(len(mass))] for k, v in grid.items()}

    k_grid = _stiffness(progs.spec, ref, actions)  # N/m
    coarse = np.asarray(mass_bins(mass))  # (E, bins) one-hot of BIN_NAMES

    def by_bin(o):
        return _by_bin(o, coarse)

    baselines = {"best_constant": best_out, "oracle": oracle_out, "fixed": fixed_out,
                 "random": random_out}  # fmt: skip
    per_member = []
    for i in range(m):
        own = {k: v[i] for k, v in learned.items()}
        w = live[i].astype(float)  # (T, E)
        k_bins = {}
        k_time = {}
        for b, name in enumerate(BIN_NAMES):
            sel = coarse[:, b] > 0
            ww = w[:, sel]
            if ww.sum() > 0:
                kk = learned_k[i][:, sel]
                k_bins[name] = [float((kk[..., a] * ww).sum() / ww.sum()) for a in range(3)]
                # K against time (mean over the bin's live episodes)
                cnt = np.maximum(ww.sum(1), 1e-9)
                k_time[name] = [
                    [float(x) for x in (kk[..., a] * ww).sum(1) / cnt] for a in range(3)
                ]
        per_member.append(
            {
                **judge(own, baselines, mass),
                "stiffness_by_mass_n_per_m": k_bins,
                "stiffness_vs_step_n_per_m": k_time,
            }
        )
    return {
        "episodes": len(mass),
        "mass_kg": mass.tolist(),
        "mass_bins": {name: list(b) for name, b in zip(BIN_NAMES, MASS_BINS, strict=True)},
        "grid": {
            "levels": levels,
            "actions": actions.tolist(),
            "stiffness_n_per_m": k_grid.tolist(),
            "reward": grid["reward"].mean(1).tolist(),
            "held": grid["held"].mean(1).tolist(),
        },
        "best_constant": {
            "index": best,
            "stiffness_n_per_m": k_grid[best].tolist(),
            **rates(best_out),
            "by_mass": by_bin(best_out),
        },  # fmt: skip
        "oracle": {
            **rates(oracle_out),
            "by_mass": by_bin(oracle_out),
            "bins": [
                {**b, "stiffness_n_per_m": k_grid[b["constant"]].tolist()} for b in oracle_bins
            ],
        },
        "fixed": {**rates(fixed_out), "by_mass": by_bin(fixed_out)},
        "random": {**rates(random_out), "by_mass": by_bin(random_out)},
        "members": per_member,
    }


@functools.cache
def schedule_act(obs_mode: str, episode_steps: int):
    """An open-loop stiffness schedule as a policy `act(params, obs)` for `rollouts.policy_rounds`:
    params is (S, act_dim), one constant action per segment of S equal segments of the episode
    (step t of T = episode_steps in segment t S // T), chosen by the elapsed fraction alone
    (`UR5Env.obs_fraction`): it never reads the state. One function per observation mode and
    length, so every schedule of a search shares one program. params of shape (B, S, act_dim)
    give each of a round's B episodes its own schedule (a per-mass oracle judged in one pass:
    each episode takes its mass bin's choice)."""

    def act(params, obs):
        frac = UR5Env.obs_fraction(obs, obs_mode)
        segments = params.shape[-2]
        # the step itself, rounded back from t / T: float32's floor(t / T * S) puts steps 5,
        # 10, 15, 20, 30 and 40 of 50 in the segment before theirs when S = 10
        step = jnp.round(frac * episode_steps).astype(jnp.int32)
        seg = jnp.clip(step * segments // episode_steps, 0, segments - 1)
        if params.ndim == 3:  # one schedule per episode of the round
            return jnp.take_along_axis(params, seg[:, None, None], axis=1)[:, 0]
        return params[seg]

    return act


def bin_of(mass: np.ndarray, edges) -> np.ndarray:
    """Each episode's bin of `edges` (kg): [edge_b, edge_b+1), the last bin closed."""
    edges = np.asarray(edges, np.float64)
    return np.clip(np.searchsorted(edges, mass, side="right") - 1, 0, len(edges) - 2)


def fine_mass_bins(mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(edges, bin of each episode): the oracle's fine mass bins of ORACLE_BIN_KG over the
    episodes' masses."""
    edges = np.arange(
        math.floor(mass.min() / ORACLE_BIN_KG), math.ceil(mass.max() / ORACLE_BIN_KG) + 1
    ) * ORACLE_BIN_KG  # fmt: skip
    return edges, bin_of(mass, edges)


def rates(o: dict, mask=None) -> dict:
    """Means of per-episode outcomes (where mask; None where mask selects nothing)."""
    return {
        k: float(v.mean()) if mask is None else float(v[mask].mean()) if mask.any() else None
        for k, v in o.items()
    }


def _by_bin(o: dict, coarse: np.ndarray) -> dict:
    return {name: rates(o, coarse[:, b] > 0) for b, name in enumerate(BIN_NAMES)}


def judge(own: dict, baselines: dict, mass: np.ndarray) -> dict:
    """One policy's per-episode outcomes (reward, held, success: arrays over the episodes)
    against each baseline's on the SAME episodes (`baselines`: name -> outcomes, e.g. those
    `compare` found): its rates overall and by mass bin, and the paired gain in return and
    held over every baseline, overall and per mass bin, with 95% CIs."""
    coarse = np.asarray(mass_bins(np.asarray(mass)))
    for name, base in baselines.items():
        if np.shape(base["reward"]) != np.shape(own["reward"]):
            raise ValueError(f"baseline {name!r} was judged on other episodes than the policy")
    return {
        "learned": rates(own),
        "learned_by_mass": _by_bin(own, coarse),
        "gain": {
            name: {
                metric: {
                    "all": paired_gain(own[metric], base[metric]),
                    **{
                        bn: paired_gain(own[metric], base[metric], coarse[:, b] > 0)
                        for b, bn in enumerate(BIN_NAMES)
                        if (coarse[:, b] > 0).any()
                    },
                }
                for metric in ("reward", "held")
            }
            for name, base in baselines.items()
        },
    }


# ---- the searched baselines (issue 32) -------------------------------------------------------
# The compass search's first step and resolution, N/m: the study's grid stepped 1000 N/m.
ORACLES = ("constant", "schedule")  # the per-mass oracles a verdict may search and judge
PARTIAL = "partial"  # search_choices' key for the state of a search stopped mid-way
SEARCH_STEP = 1000.0
SEARCH_MIN_STEP = 50.0


def outcomes(evs, n: int | None = None) -> dict[str, np.ndarray]:
    """Per-episode outcomes (`stats.outcomes`, the mass and the task's peak contact force) of
    one run's evaluation rounds (`rollouts.rounds`, `rollouts.policy_rounds`), concatenated,
    the first `n` kept."""
    end = jax.tree.map(lambda *xs: np.concatenate(xs), *[ev.end for ev in evs])
    out = {
        **stats.outcomes(end),
        "mass": np.asarray(end.mass, np.float64),
        "peak_force": np.asarray(end.peak_force, np.float64),
    }
    return {k: v[:n] for k, v in out.items()}


def mean_stiffness(evs, n: int | None = None) -> np.ndarray:
    """(n, 3) each episode's stiffness (N/m per axis) averaged over the steps of its first
    episode, from evaluation rounds (`rollouts.rounds`), concatenated, the first `n` kept."""
    ks = []
    for ev in evs:
        live = np.asarray(ev.live, np.float64)  # (T, B)
        k = np.asarray(ev.frames.stiffness, np.float64)  # (T, B, 3)
        ks.append((k * live[..., None]).sum(0) / np.maximum(live.sum(0), 1.0)[:, None])
    return np.concatenate(ks)[:n]


def step_stiffness(evs, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """((n, T, 3) each episode's stiffness per step, N/m; (n, T) whether its first episode was
    still live then), from evaluation rounds, concatenated, the first `n` kept."""
    k = np.concatenate([np.asarray(ev.frames.stiffness, np.float64).swapaxes(0, 1) for ev in evs])
    live = np.concatenate([np.asarray(ev.live, bool).T for ev in evs])
    return k[:n], live[:n]


def stiffness_profile(k: np.ndarray, live: np.ndarray) -> np.ndarray:
    """(T, 3) the mean stiffness at each step over the episodes live then (`step_stiffness`);
    a step no episode reached keeps the last step's."""
    w = live.astype(np.float64)[..., None]
    count = w.sum(0)
    prof = (k * w).sum(0) / np.maximum(count, 1.0)
    for t in range(1, len(prof)):
        if count[t, 0] == 0:
            prof[t] = prof[t - 1]
    return prof


@dataclasses.dataclass(frozen=True)
class Episodes:
    """A set of episodes a schedule is scored on: one run's programs, their Hyper (the mass
    range decides the masses), a key never used for another choice, and a count."""

    progs: Programs
    hyper: Hyper
    key: jax.Array
    n: int

    def with_masses(self, lo: float, hi: float) -> Episodes:
        def like(old, new):  # the same type as before: the same compiled program
            return float(new) if isinstance(old, float) else jnp.asarray(new, jnp.result_type(old))

        e = self.hyper.env
        env = e._replace(mass_low=like(e.mass_low, lo), mass_high=like(e.mass_high, hi))
        return dataclasses.replace(self, hyper=self.hyper._replace(env=env))

    def _vic(self):
        vic = dyn.CONTROLLERS.index("vic")
        return self.hyper._replace(env=self.hyper.env._replace(controller=jnp.int32(vic)))

    def k_box(self) -> tuple[float, float]:
        """The stiffness a search may choose, N/m per axis: the non-negative part of the law's
        range (`_k_span`)."""
        lo, hi = _k_span(self.progs.spec, self.hyper)
        return max(lo, 0.0), hi

    def _actions(self, k):
        return dyn.stiffness_to_action(
            np.asarray(k, np.float64), *_k_span(self.progs.spec, self.hyper)
        )

    def outcomes(self, schedule_k) -> dict[str, np.ndarray]:
        """Per-episode outcomes of the (S, 3) stiffness schedule (N/m) under the `vic` law."""
        k = np.asarray(schedule_k, np.float64).reshape(-1, 3)
        params = jnp.asarray(self._actions(k), jnp.float32)
        act = schedule_act(self.progs.spec.env.obs, self.progs.spec.env.episode_steps)
        rounds = rollouts.policy_rounds(self.progs, act, params, self._vic(), self.key, self.n)
        return outcomes(rounds, self.n)

    def scores(self, schedules_k, width: int | None = None) -> np.ndarray:
        """(P,) mean returns of P (S, 3) stiffness schedules (N/m) on these episodes: the P
        play each round in one call (`Programs.policy_program(batched=True)`), padded with
        the last to `width` so that every batch of a search shares one program. What a search
        pays for a batch is then its physics, not P rounds' overhead."""
        k = np.asarray(schedules_k, np.float64)
        if k.ndim != 3 or k.shape[2] != 3:
            raise ValueError(f"scores wants (P, S, 3) schedules, got {k.shape}")
        p = len(k)
        k = np.concatenate([k, np.repeat(k[-1:], max(width or p, p) - p, 0)])
        params = jnp.asarray(self._actions(k), jnp.float32)
        act = schedule_act(self.progs.spec.env.obs, self.progs.spec.env.episode_steps)
        evs = rollouts.policy_rounds(
            self.progs, act, params, self._vic(), self.key, self.n, batched=True
        )
        return np.array([
            outcomes([jax.tree.map(lambda x, i=i: x[i], ev) for ev in evs], self.n)["reward"].mean()
            for i in range(p)
        ])  # fmt: skip

    def outcomes_each(self, schedules_k) -> dict[str, np.ndarray]:
        """Per-episode outcomes with episode i under its own (S, 3) schedule `schedules_k[i]`
        ((n, S, 3), N/m), in the rounds one schedule would take."""
        k = np.asarray(schedules_k, np.float64)
        if k.ndim != 3 or k.shape[0] != self.n or k.shape[2] != 3:
            raise ValueError(f"outcomes_each wants ({self.n}, S, 3) schedules, got {k.shape}")
        b = self.progs.spec.num_envs
        count = math.ceil(self.n / b)
        a = np.concatenate([k, np.repeat(k[-1:], count * b - self.n, 0)])  # pad the last round
        params = [jnp.asarray(self._actions(a[r * b : (r + 1) * b]), jnp.float32)
                  for r in range(count)]  # fmt: skip
        act = schedule_act(self.progs.spec.env.obs, self.progs.spec.env.episode_steps)
        rounds = rollouts.policy_rounds(
            self.progs, act, params, self._vic(), self.key, self.n, per_round=True
        )
        return outcomes(rounds, self.n)


def search_schedule(
    episodes: Episodes,
    start_k,
    segments: int = 1,
    step=SEARCH_STEP,
    min_step=SEARCH_MIN_STEP,
    resume: dict | None = None,
    on_batch=None,
    pattern: bool = False,
    max_batches: int | None = None,
) -> dict:
    """The (segments, 3) open-loop stiffness schedule (segments = 1: a constant, K_x, K_y,
    K_z untied) with the highest mean return on `episodes`, found by `search.compass` (with
    its pattern move if `pattern`) from `start_k` ((3,) or (segments, 3), N/m) over the law's
    K range (`Episodes.k_box`).
    Resumable: `on_batch(partial)` gets {"state": the compass state, "seconds": so far} after
    every batch, and `resume=partial` goes on from it (the seconds of an interrupted batch
    are lost, not counted). With `max_batches` the search stops after that many batches: the
    choice then says `converged: false` and keeps its `state`, so a later search with a larger
    budget (or none) goes on from it."""
    lo, hi = episodes.k_box()
    x0 = _search_start(episodes, start_k, segments).reshape(-1)

    def evaluate(points):
        # a compass batch is at most 2 x D points (and the pattern move), padded to one program;
        # the start alone gets a program of its own (one compile, not 2 D rounds of physics)
        width = 1 if len(points) == 1 else 2 * x0.size + int(pattern)
        return episodes.scores(points.reshape(len(points), segments, 3), width=width)

    t0 = time.perf_counter()
    before = float(resume["seconds"]) if resume else 0.0

    def batch(state):
        on_batch({"state": state.as_dict(), "seconds": before + time.perf_counter() - t0})

    res = search.compass(evaluate, x0, step, min_step, lo, hi,
                         on_batch=batch if on_batch is not None else None,
                         resume=resume["state"] if resume else None, pattern=pattern,
                         max_batches=max_batches)  # fmt: skip
    out = {
        "stiffness_n_per_m": res.x.reshape(segments, 3).tolist(),
        "selection_return": res.value,
        "start_return": res.start_value,
        "evals": res.evals,
        "batches": res.batches,
        "episode_rounds": res.evals * math.ceil(episodes.n / episodes.progs.spec.num_envs),
        "seconds": before + time.perf_counter() - t0,
        "pattern": pattern,
        "engine": episodes.progs.spec.env.engine,
        "start_n_per_m": x0.reshape(segments, 3).tolist(),
        "converged": res.converged,
    }
    if not res.converged:  # a budget's lower bound: what a larger budget goes on from
        out["state"] = res.state.as_dict()
    return out


def _search_start(episodes: Episodes, start_k, segments: int) -> np.ndarray:
    """The (segments, 3) point a search starts from: `start_k` per segment, inside the law's
    box (what its choice records as `start_n_per_m`)."""
    lo, hi = episodes.k_box()
    return np.clip(np.broadcast_to(np.asarray(start_k, np.float64), (segments, 3)), lo, hi)


def oracle_edges(selection: Episodes, bin_kg: float) -> np.ndarray:
    """The per-mass oracles' bin edges over the selection's mass range (the last bin may be
    narrower)."""
    lo, hi = float(selection.hyper.env.mass_low), float(selection.hyper.env.mass_high)
    edges = np.arange(lo, hi + 1e-9, bin_kg)
    return np.append(edges, hi) if edges[-1] < hi - 1e-9 else edges


def _per_bin_episodes(selection: Episodes, per_bin: Episodes | int | None) -> Episodes:
    """The oracles' episodes: `per_bin` itself, or a count (default all) of the selection's."""
    if per_bin is None or isinstance(per_bin, int):
        return dataclasses.replace(selection, n=per_bin or selection.n)
    return per_bin


def search_choices(
    selection: Episodes,
    start_k,
    segments: int = 3,
    bin_kg: float = ORACLE_BIN_KG,
    per_bin: Episodes | int | None = None,
    chosen: dict | None = None,
    on_choice=None,
    oracles: tuple[str, ...] = ORACLES,
    pattern: bool = False,
    max_batches: int | None = None,
) -> dict:
    """The choices of `searched_baselines`, made on `selection` (and `per_bin` for the
    oracles): "constant", "schedule", and "constant_oracle/B", "schedule_oracle/B" per mass
    bin B (for the `oracles` asked), each search made now with the pattern move if `pattern`
    (a choice records its own). Resumable: `chosen` holds choices made before, which are
    not searched again, and under PARTIAL the state of a search stopped mid-way, which goes
    on from there; `on_choice(chosen)` is called after every new choice and every batch of a
    search (to save it; PARTIAL is in it while a search is unfinished).
    `max_batches` budgets every search (`search_schedule`); a choice a smaller budget stopped
    goes on from its state under a larger one (or none), and a choice made from a start
    that has moved since (the schedule from a constant searched further) is searched again."""
    per_bin = _per_bin_episodes(selection, per_bin)
    chosen = dict(chosen or {})
    partial = dict(chosen.pop(PARTIAL, {}))

    def saved():
        return {**chosen, PARTIAL: dict(partial)} if partial else dict(chosen)

    def choose(name, fn, start):
        start = np.asarray(start, np.float64)
        c, p = chosen.get(name), partial.get(name)
        if c is not None and "start_n_per_m" in c and not np.array_equal(c["start_n_per_m"],
                                                                         start):  # fmt: skip
            del chosen[name]  # made from where its start stood before it moved
        elif c is not None and not c.get("converged", True):
            if max_batches is None or c["batches"] < max_batches:
                partial[name] = {"state": c["state"], "seconds": c["seconds"]}
                del chosen[name]
        if p is not None and not np.array_equal(np.reshape(p["state"]["path"][0][0], start.shape),
                                                start):  # fmt: skip
            partial.pop(name)  # in flight from a start that has moved since
        if name not in chosen:

            def on_batch(p):
                partial[name] = p
                if on_choice is not None:
                    on_choice(saved())

            chosen[name] = fn(start, resume=partial.get(name), on_batch=on_batch,
                              pattern=pattern, max_batches=max_batches)  # fmt: skip
            partial.pop(name, None)
            if on_choice is not None:
                on_choice(saved())
        return chosen[name]

    choose("constant", lambda x0, **kw: search_schedule(selection, x0, 1, **kw),
           _search_start(selection, start_k, 1))  # fmt: skip
    best = chosen["constant"]["stiffness_n_per_m"]
    choose("schedule", lambda x0, **kw: search_schedule(selection, x0, segments, **kw),
           np.repeat(best, segments, 0))  # fmt: skip
    edges = oracle_edges(selection, bin_kg)
    for name in _checked(oracles):
        start = chosen[name]["stiffness_n_per_m"]
        for b in range(len(edges) - 1):
            part = per_bin.with_masses(edges[b], edges[b + 1])
            span = [float(edges[b]), float(edges[b + 1])]
            choose(f"{name}_oracle/{b}", functools.partial(_bin_search, part, span), start)
    return chosen


def _bin_search(part: Episodes, span: list, start, **resumable) -> dict:
    return {"mass_kg": span, **search_schedule(part, start, len(start), **resumable)}


def _checked(oracles) -> tuple[str, ...]:
    bad = [o for o in oracles if o not in ORACLES]
    if bad:
        raise ValueError(f"oracles {bad}: allowed {list(ORACLES)}")
    return tuple(oracles)


def judge_choices(chosen: dict, test: Episodes, edges, oracles: tuple[str, ...] = ORACLES) -> dict:
    """Per-episode outcomes of every choice on `test`: the constant and the schedule, and
    each of the `oracles` with every test episode under its mass bin's choice (one pass)."""
    out = {name: test.outcomes(chosen[name]["stiffness_n_per_m"])
           for name in ("constant", "schedule")}  # fmt: skip
    mass = out["constant"]["mass"]
    edges = np.asarray(edges, np.float64)
    fine = bin_of(mass, edges)
    for name in _checked(oracles):
        bins = [chosen[f"{name}_oracle/{b}"] for b in range(len(edges) - 1)]
        each = np.stack([bins[f]["stiffness_n_per_m"] for f in fine])
        out[f"{name}_oracle"] = test.outcomes_each(each)
        if not np.array_equal(out[f"{name}_oracle"]["mass"], mass):
            raise RuntimeError("the oracle was judged on other episodes than the constant")
    return {"test": out, "test_mass": mass, "mass_edges": edges.tolist()}


def searched_baselines(
    selection: Episodes,
    test: Episodes,
    start_k,
    segments: int = 3,
    bin_kg: float = ORACLE_BIN_KG,
    per_bin: Episodes | int | None = None,
    chosen: dict | None = None,
    on_choice=None,
    oracles: tuple[str, ...] = ORACLES,
    pattern: bool = False,
    max_batches: int | None = None,
) -> dict:
    """The strongest baselines without feedback, chosen on `selection` and judged on `test`
    (episodes no choice was made on): the best constant (searched, untied), the best open-loop
    schedule of `segments` (from the best constant), and each one's per-mass oracle (searched
    per `bin_kg` bin of the selection's mass range, from the overall winner, on `per_bin`:
    episodes of their own (an Episodes whose masses are set per bin), or a count of the
    selection's; on the test episodes each episode takes its bin's choice, in one pass).
    Per-episode test outcomes under "test", every choice and its cost under "chosen";
    resumable, searched with the pattern move if `pattern` and within `max_batches` a search
    (`search_choices`)."""
    per_bin = _per_bin_episodes(selection, per_bin)
    for name, eps in (("baselines", selection), ("oracles", per_bin)):
        if np.array_equal(np.asarray(eps.key), np.asarray(test.key)):
            raise ValueError(
                f"the {name} must be judged on other episodes than they were chosen on"
            )
    chosen = search_choices(
        selection, start_k, segments, bin_kg, per_bin, chosen, on_choice, oracles, pattern,
        max_batches,
    )  # fmt: skip
    edges = oracle_edges(selection, bin_kg)
    return {"chosen": chosen, **judge_choices(chosen, test, edges, oracles)}


# ---- the table over seeds ---------------------------------------------------------------------
# two-sided 95% Student t quantiles by degrees of freedom (seeds - 1)
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def over_seeds(values) -> dict:
    """Mean over seeds with its 95% CI (Student t over the seeds' values)."""
    x = np.asarray(values, np.float64)
    n = x.size
    mean = float(x.mean())
    if n < 2:
        return {"mean": mean, "ci95": [float("nan")] * 2, "seeds": n}
    half = _T95.get(n - 1, 1.96) * float(x.std(ddof=1)) / math.sqrt(n)
    return {"mean": mean, "ci95": [mean - half, mean + half], "seeds": n}


def by_variant(comparison: dict) -> dict[str, list[int]]:
    """Member positions grouped by their swept values apart from the seed."""
    out: dict[str, list[int]] = {}
    for i, v in enumerate(comparison["member_values"]):
        name = ", ".join(f"{k}={v[k]}" for k in v if k != "seed") or "all"
        out.setdefault(name, []).append(i)
    return out


def seed_summary(comparison: dict) -> dict:
    """Per variant: the learned return and held rate, and the gain over each baseline (all
    masses and per mass bin), as means over seeds with 95% CIs over seeds."""
    out = {}
    for name, idx in by_variant(comparison).items():
        ms = [comparison["members"][i] for i in idx]
        row = {
            "reward": over_seeds([m["learned"]["reward"] for m in ms]),
            "held": over_seeds([m["learned"]["held"] for m in ms]),
            "gain": {},
            "stiffness_by_mass_n_per_m": {
                b: np.mean([m["stiffness_by_mass_n_per_m"][b] for m in ms], 0).tolist()
                for b in ms[0]["stiffness_by_mass_n_per_m"]
            },
        }
        for base in ms[0]["gain"]:
            row["gain"][base] = {
                part: over_seeds([m["gain"][base]["reward"][part]["mean"] for m in ms])
                for part in ms[0]["gain"][base]["reward"]
            }
        out[name] = row
    return out


def table(comparison: dict) -> str:
    """Markdown: per variant, the return gain of the learned policy over each baseline (mean
    over seeds [95% CI]), overall and per mass bin, and the baselines' own returns."""

    def ci(g):
        return f"{g['mean']:+.1f} [{g['ci95'][0]:+.1f}, {g['ci95'][1]:+.1f}]"

    summary = seed_summary(comparison)
    parts = ["all", *BIN_NAMES]
    lines = [
        f"episodes per policy: {comparison['episodes']}; best constant K = "
        f"{np.round(comparison['best_constant']['stiffness_n_per_m'])} N/m",
        "| policy | return (all) | " + " | ".join(f"return {p}" for p in BIN_NAMES) + " | held |",
        "|---|---|" + "---|" * len(BIN_NAMES) + "---|",
    ]
    for base in ("best_constant", "oracle", "fixed", "random"):
        b = comparison[base]
        cells = [f"{b['by_mass'][p]['reward']:.1f}" if b["by_mass"][p]["reward"] is not None
                 else "-" for p in BIN_NAMES]  # fmt: skip
        lines.append(
            f"| {base} | {b['reward']:.1f} | " + " | ".join(cells) + f" | {b['held']:.3f} |"
        )
    lines += [
        "",
        "| variant | learned return | held | gain vs | " + " | ".join(parts) + " |",
        "|---|---|---|---|" + "---|" * len(parts),
    ]
    for name, row in summary.items():
        for base, g in row["gain"].items():
            cells = [ci(g[p]) if p in g else "-" for p in parts]
            lines.append(
                f"| {name} | {row['reward']['mean']:.1f} | {row['held']['mean']:.3f} | {base} | "
                + " | ".join(cells)
                + " |"
            )
    return "\n".join(lines)
