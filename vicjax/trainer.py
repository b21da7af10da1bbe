"""The jitted TD3 training program: `make_trainer(spec)` -> init / chunk / evaluation rollouts.

Owns the program's contract (`TrainSpec`: everything static a program is built from, hashable;
`Hyper`: everything it traces), the training state (environments, TD3 networks and optimisers,
replay, key, counters), one training iteration (all environments step; their transitions enter
the replay; a fixed number of TD3 updates), the `lax.scan` over a chunk of iterations with its
summed statistics, the greedy first-episode rollout that evaluation, trajectory plots and the
pick share, and the mass bins every report uses. Everything here is pure and jittable; the
host loops are in `vicjax.runner`. This module never reads a config: the config module builds
a `TrainSpec` and a `Hyper` for it.

The environment is anything with the batched `reset` / `step` / `transition` of
`vicjax.env.Environment` and `StepMetrics`-shaped metrics, so the trainer is tested on a fake
environment without MuJoCo. Keys are split once per iteration into named subkeys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from vicjax import env as vic_env
from vicjax import parallel
from vicjax.replay import ReplayState, Transition, replay_add, replay_init, replay_sample
from vicjax.td3 import (
    TD3Config,
    TD3Hparams,
    TD3State,
    td3_act,
    td3_explore,
    td3_init,
    td3_update,
)

# The mass bins of every report: [1, 2), [2, 3), [3, 4] kg (the last bin is closed).
MASS_BINS = ((1.0, 2.0), (2.0, 3.0), (3.0, 4.0))
BIN_NAMES = tuple(f"{lo:g}_{hi:g}kg" for lo, hi in MASS_BINS)


def mass_bins(mass):
    """(..., 3) bool: which of MASS_BINS each mass falls in."""
    last = MASS_BINS[-1][1]
    return jnp.stack([(mass >= lo) & ((mass < hi) | (hi == last)) for lo, hi in MASS_BINS], axis=-1)


@dataclasses.dataclass(frozen=True)
class TrainSpec:
    """The static contract of a training program: equal specs share one compiled program."""

    env: vic_env.EnvConfig
    td3: TD3Config
    batch_size: int
    updates_per_iteration: int
    buffer_size: int
    warmup_steps: int  # env steps of uniformly random actions before the policy acts
    chunk: int  # iterations per jitted chunk

    @property
    def num_envs(self) -> int:
        return self.env.num_envs

    @property
    def warmup_iterations(self) -> int:
        return math.ceil(self.warmup_steps / self.num_envs)


class Hyper(NamedTuple):
    """Traced hyperparameters: everything a sweep may vmap over."""

    td3: TD3Hparams
    env: vic_env.EnvParams


class TrainState(NamedTuple):
    env: vic_env.EnvState
    td3: TD3State
    replay: ReplayState
    key: jax.Array
    iteration: jax.Array  # int32 iterations done (env steps = iteration * num_envs)


class EpisodeSums(NamedTuple):
    """Sums over finished episodes; `vicjax.runner.summarise` turns them into means."""

    episodes: jax.Array
    successes: jax.Array
    returns: jax.Array
    final_dist: jax.Array  # (3,) per-axis |x_d - p| at episode end
    final_norm: jax.Array  # Euclidean distance at episode end
    dropped: jax.Array
    diverged: jax.Array
    bin_episodes: jax.Array  # (3,)
    bin_successes: jax.Array  # (3,)
    held: jax.Array  # episodes that ended held (within success_dist for the last N steps)
    bin_held: jax.Array  # (3,)
    overshoot: jax.Array  # m, summed over episodes
    settle_steps: jax.Array  # steps before the final hold began, summed over held episodes

    @staticmethod
    def zeros() -> EpisodeSums:
        z, z3 = jnp.zeros((), jnp.float32), jnp.zeros((3,), jnp.float32)
        return EpisodeSums(z, z, z, z3, z, z, z, z3, z3, z, z3, z, z)

    @staticmethod
    def of(m: vic_env.StepMetrics, weight) -> EpisodeSums:
        """The sums of a batch of episode ends (`m` at each end), each counted with `weight`."""
        w = weight.astype(jnp.float32)
        bins = mass_bins(m.mass).astype(jnp.float32)
        succ = w * m.success
        held = w * m.held
        return EpisodeSums(
            episodes=w.sum(),
            successes=succ.sum(),
            returns=(w * m.episode_return).sum(),
            final_dist=(w[:, None] * m.dist).sum(0),
            final_norm=(w * jnp.linalg.norm(m.dist, axis=-1)).sum(),
            dropped=(w * m.dropped).sum(),
            diverged=(w * m.diverged).sum(),
            bin_episodes=(w[:, None] * bins).sum(0),
            bin_successes=(succ[:, None] * bins).sum(0),
            held=held.sum(),
            bin_held=(held[:, None] * bins).sum(0),
            overshoot=(w * m.overshoot).sum(),
            settle_steps=(held * m.settle_steps).sum(),
        )


class LearnerSums(NamedTuple):
    updates: jax.Array  # TD3 updates done
    actor_updates: jax.Array  # of which delayed actor updates (the actor loss is theirs)
    critic_loss: jax.Array
    actor_loss: jax.Array
    q_mean: jax.Array


class ChunkStats(NamedTuple):
    episodes: EpisodeSums
    learner: LearnerSums


def _add(a, b):
    return jax.tree.map(jnp.add, a, b)


class IterKeys(NamedTuple):
    next: jax.Array
    explore: jax.Array
    random: jax.Array
    update: jax.Array


class Episode(NamedTuple):
    """Each environment's first episode from a given start: its end-of-episode metrics, the
    observation it ended in, and per step (leading axis T) what `record` returned and whether
    the step belonged to the first episode."""

    end: vic_env.StepMetrics
    final_obs: jax.Array
    record: Any
    live: jax.Array  # (T, B) bool


class Policy(NamedTuple):
    """What acts in an evaluation, traced so that one program evaluates them all on the same
    episodes: kind LEARNED the actor's greedy action, CONSTANT `action` at every step (a
    constant stiffness: the baselines), RANDOM uniform actions in [-1, 1], EXPLORE the actor's
    action with the training's Gaussian exploration noise (td3.explore_noise), clipped."""

    kind: jax.Array  # int32
    action: jax.Array  # (act_dim,) for CONSTANT

    LEARNED = 0
    CONSTANT = 1
    RANDOM = 2
    EXPLORE = 3

    @staticmethod
    def of(kind: int, action=None, act_dim: int = 3) -> Policy:
        a = jnp.zeros((act_dim,), jnp.float32) if action is None else jnp.asarray(action)
        return Policy(jnp.int32(kind), a.astype(jnp.float32))


class Evaluation(NamedTuple):
    """An evaluation round: the sums of its episodes, each episode's end, and what they
    looked like."""

    sums: EpisodeSums
    end: Any  # StepMetrics of each environment's first episode at its end (B, ...)
    start: Any  # the environments' Frame at reset (B, ...)
    frames: Any  # their Frames after each step (T, B, ...)
    live: jax.Array  # (T, B) the step belongs to the first episode
    goal: jax.Array  # (B, 3)
    mass: jax.Array  # (B,)


def first_episodes(
    env, policy: Callable, state, params, record: Callable | None = None, key=None
) -> Episode:
    """Runs `policy(obs, key) -> action` from `state` (a batch) for one episode of every
    environment, with `env.transition` (no resets): the one place where "count only each
    environment's first episode" is written. record(state, action, next_state) -> pytree is
    kept per step, e.g. joint positions for a video. `key` feeds the policy, one subkey a
    step (a deterministic policy ignores it).

    An episode that ends at its success (the thesis's lift and approach) is run on past it to
    the time limit (`env.run_on`): its own metrics (success, return, length, final distance)
    are those of the step it ended at, while held, overshoot and settling are read at the time
    limit, so that "held" is the stricter success (still within the radius, for the last
    hold_steps steps, when the time is up) and not a flag that a success termination always
    leaves false. `live` and `record` follow the episode itself."""
    n, horizon = env.cfg.num_envs, env.cfg.episode_steps
    keys = jax.random.split(jax.random.PRNGKey(0) if key is None else key, horizon)
    run, ends_on_success = env.run_on(params)

    def keep(mask, old, new):
        return jax.tree.map(lambda o, v: jnp.where(_bcast(mask, v), v, o), old, new)

    def body(carry, k):
        s, live, running, end, limit, final_obs = carry
        action = policy(s.obs, k)
        nxt = env.transition(s, action, run)
        at_limit = nxt.terminated | (nxt.t >= horizon)
        done = at_limit | (ends_on_success & nxt.metrics.success)
        m = nxt.metrics._replace(done=done)
        end = keep(live & done, end, m)
        limit = keep(running & at_limit, limit, m)
        final_obs = jnp.where((live & done)[:, None], nxt.obs, final_obs)
        rec = None if record is None else record(s, action, nxt)
        return (nxt, live & ~done, running & ~at_limit, end, limit, final_obs), (rec, live)

    end0 = state.metrics._replace(done=jnp.zeros((n,), bool))
    alive = jnp.ones((n,), bool)
    init = (state, alive, alive, end0, end0, state.obs)
    (_, _, _, end, limit, final_obs), (rec, live) = jax.lax.scan(body, init, keys)
    end = end._replace(held=limit.held, overshoot=limit.overshoot, settle_steps=limit.settle_steps)
    return Episode(end=end, final_obs=final_obs, record=rec, live=live)


def _bcast(mask, x):
    return mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim))


@dataclasses.dataclass(frozen=True, eq=False)
class Trainer:
    spec: TrainSpec
    env: Any  # a vicjax.env.Environment
    # Set when the environment batch is spread over devices: each sampled TD3 batch is split
    # the same way, so every device differentiates its share and XLA's all-reduce averages
    # the gradients; the learner stays replicated.
    batch_sharding: Any = None

    @property
    def num_envs(self) -> int:
        return self.spec.num_envs

    # ---- pure functions (jit them; vmap them over keys and Hyper for sweeps) ----------------
    def init(self, key: jax.Array, hyper: Hyper) -> TrainState:
        k_env, k_td3, k_run = jax.random.split(key, 3)
        env_state = self.env.reset(k_env, hyper.env)
        t = self.spec.td3
        example = Transition(
            obs=jnp.zeros((t.obs_dim,)),
            action=jnp.zeros((t.act_dim,)),
            reward=jnp.zeros(()),
            next_obs=jnp.zeros((t.obs_dim,)),
            terminated=jnp.zeros(()),
        )
        return TrainState(
            env=env_state,
            td3=td3_init(k_td3, t),
            replay=replay_init(self.spec.buffer_size, example),
            key=k_run,
            iteration=jnp.zeros((), jnp.int32),
        )

    def chunk(self, ts: TrainState, hyper: Hyper) -> tuple[TrainState, ChunkStats]:
        """`spec.chunk` training iterations, with their summed statistics."""

        def body(carry, _):
            return self._iteration(carry, hyper), None

        zeros = ChunkStats(
            episodes=EpisodeSums.zeros(),
            learner=LearnerSums(*([jnp.zeros((), jnp.float32)] * 5)),
        )
        (ts, stats), _ = jax.lax.scan(body, (ts, zeros), None, length=self.spec.chunk)
        return ts, stats

    def _iteration(self, carry, hyper: Hyper):
        ts, stats = carry
        spec = self.spec
        keys = IterKeys(*jax.random.split(ts.key, 4))
        obs = ts.env.obs
        warm = ts.iteration < spec.warmup_iterations
        random = jax.random.uniform(
            keys.random, (self.num_envs, spec.td3.act_dim), minval=-1.0, maxval=1.0
        )
        noisy = td3_explore(ts.td3.actor, obs, keys.explore, hyper.td3.explore_noise)
        action = jnp.where(warm, random, noisy)
        env_state = self.env.step(ts.env, action, hyper.env)
        transitions = Transition(
            obs=obs,
            action=action,
            reward=env_state.reward,
            # the observation the step reached, not the next episode's first: a time limit
            # is bootstrapped through from where the episode really got to
            next_obs=env_state.final_obs,
            # a time limit is terminal only where the observation carries the time
            terminated=env_state.terminated.astype(jnp.float32),
        )
        replay = replay_add(ts.replay, transitions)
        td3_state, learner = self._updates(ts.td3, replay, keys.update, hyper, warm)

        m = env_state.metrics
        stats = ChunkStats(
            episodes=_add(stats.episodes, EpisodeSums.of(m, m.done)),
            learner=_add(stats.learner, learner),
        )
        ts = TrainState(
            env=env_state,
            td3=td3_state,
            replay=replay,
            key=keys.next,
            iteration=ts.iteration + 1,
        )
        return ts, stats

    def _updates(self, td3_state, replay, key, hyper: Hyper, warm):
        spec = self.spec
        zero = jnp.zeros((), jnp.float32)
        nothing = LearnerSums(zero, zero, zero, zero, zero)
        if spec.updates_per_iteration == 0:
            return td3_state, nothing

        def updates(c):
            def one(c, k):
                k_sample, k_td3 = jax.random.split(k)
                batch = replay_sample(replay, k_sample, spec.batch_size)
                if self.batch_sharding is not None:
                    batch = jax.lax.with_sharding_constraint(batch, self.batch_sharding)
                return td3_update(c, batch, k_td3, spec.td3, hyper.td3)

            c, info = jax.lax.scan(one, c, jax.random.split(key, spec.updates_per_iteration))
            info = jax.tree.map(jnp.sum, info)
            return c, LearnerSums(
                updates=jnp.float32(spec.updates_per_iteration),
                actor_updates=info["actor_updates"],
                critic_loss=info["critic_loss"],
                actor_loss=info["actor_loss"],
                q_mean=info["q_mean"],
            )

        ready = ~warm & (replay.size >= spec.batch_size)
        return jax.lax.cond(ready, updates, lambda c: (c, nothing), td3_state)

    # ---- greedy evaluation --------------------------------------------------------------------
    def evaluate(self, actor, key: jax.Array, hyper: Hyper, policy: Policy) -> Evaluation:
        """`policy`'s first episode in every environment from fresh resets drawn from `key`,
        with its frames: the same key gives the same episodes (masses, starts, goals) to
        every policy. Reads only the actor: the learner's state (replay included) is never
        copied. One program serves the training's final evaluation, its baselines and
        `vicjax.evaluate`'s plots and videos."""

        def act(obs, k):
            greedy = td3_act(actor, obs)
            k_random, k_noise = jax.random.split(k)
            random = jax.random.uniform(k_random, greedy.shape, greedy.dtype, -1.0, 1.0)
            explore = td3_explore(actor, obs, k_noise, hyper.td3.explore_noise)  # as in training
            const = jnp.broadcast_to(policy.action.astype(greedy.dtype), greedy.shape)
            by_kind = jnp.stack([greedy, const, random, explore])
            return by_kind[policy.kind]

        return self._evaluate(act, key, hyper)

    def evaluate_policy(self, act: Callable, params, key: jax.Array, hyper: Hyper) -> Evaluation:
        """Any deterministic policy `act(params, obs) -> action` (a batch of observations in,
        actions in [-1, 1] out: another library's trained actor) on the episodes of `key`:
        the same masses, starts and goals that `evaluate` gives every policy for that key."""
        return self._evaluate(lambda obs, k: act(params, obs), key, hyper)

    def _evaluate(self, act: Callable, key: jax.Array, hyper: Hyper) -> Evaluation:
        env, p = self.env, hyper.env
        k_reset, k_policy = jax.random.split(key)
        s0 = env.reset(k_reset, p)

        def record(s, action, nxt):
            return env.frames(nxt, action, p)

        ep = first_episodes(env, act, s0, p, record, k_policy)
        return Evaluation(
            sums=EpisodeSums.of(ep.end, jnp.ones((self.num_envs,), bool)),
            end=ep.end,
            start=env.frames(s0, jnp.zeros((self.num_envs, self.spec.td3.act_dim)), p),
            frames=ep.record,
            live=ep.live,
            goal=s0.goal,
            mass=s0.mass,
        )


def make_trainer(spec: TrainSpec, env: Any = None, batch_sharding: Any = None) -> Trainer:
    """The program for `spec`; `env` defaults to the UR5 environment of `spec.env`. With a
    `batch_sharding` the environments are spread the same way (each device steps its own:
    `parallel.SplitEnv`) and every sampled TD3 batch too."""
    if env is None:
        env = vic_env.UR5Env.create(spec.env)
    if batch_sharding is not None:
        env = parallel.SplitEnv(env, batch_sharding)
    return Trainer(spec=spec, env=env, batch_sharding=batch_sharding)
