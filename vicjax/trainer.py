"""The jitted TD3 training program: `make_trainer(config)` -> init / chunk / evaluate.

Owns the training state (environments, TD3 networks and optimisers, replay, key, counters), one
training iteration (all environments step; their transitions enter the replay; a fixed number
of TD3 updates), the `lax.scan` over a chunk of iterations with its summed statistics, and the
deterministic evaluation that reuses the same compiled chunk with learning switched off.
Everything here is pure and jittable; `vicjax.train` is the thin host loop around it.

Static settings come from the Config (shapes, counts, names); `Hyper` carries the floats a
sweep may vmap over. Keys are split once per iteration into named subkeys.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from vicjax import env as vic_env
from vicjax.config import Config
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

MASS_BINS = ((1.0, 2.0), (2.0, 3.0), (3.0, 4.0))  # [1,2), [2,3), [3,4] kg


def mass_bins(mass):
    """(..., 3) bool: which of MASS_BINS each mass falls in (the last bin is closed)."""
    return jnp.stack(
        [(mass >= lo) & ((mass < hi) | (hi == MASS_BINS[-1][1])) for lo, hi in MASS_BINS],
        axis=-1,
    )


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
    episodes: jax.Array  # (B,) int32 episodes finished per environment


class ChunkStats(NamedTuple):
    """Sums over a chunk; `vicjax.train.summarise` turns them into means."""

    episodes: jax.Array  # finished episodes counted
    successes: jax.Array
    returns: jax.Array
    final_dist: jax.Array  # (3,) per-axis |x_d - p| at episode end
    final_norm: jax.Array  # Euclidean distance at episode end
    dropped: jax.Array
    diverged: jax.Array
    bin_episodes: jax.Array  # (3,)
    bin_successes: jax.Array  # (3,)
    updates: jax.Array
    critic_loss: jax.Array
    actor_loss: jax.Array
    q_mean: jax.Array

    @staticmethod
    def zeros() -> ChunkStats:
        z = jnp.zeros((), jnp.float32)
        return ChunkStats(z, z, z, jnp.zeros(3), z, z, z, jnp.zeros(3), jnp.zeros(3), z, z, z, z)


@dataclasses.dataclass(frozen=True, eq=False)
class Trainer:
    config: Config
    env: vic_env.LiftEnv
    td3_cfg: TD3Config
    # Set when the environment batch is spread over devices: each sampled TD3 batch is split
    # the same way, so every device differentiates its share and XLA's all-reduce averages
    # the gradients; the learner stays replicated.
    batch_sharding: Any = None

    @property
    def num_envs(self) -> int:
        return self.env.cfg.num_envs

    @property
    def warmup_iterations(self) -> int:
        return math.ceil(self.config.td3.warmup_steps / self.num_envs)

    def hyper(self) -> Hyper:
        return Hyper(td3=self.config.td3_hparams(), env=self.config.env_params())

    # ---- pure functions (jit them; vmap them over keys and Hyper for sweeps) ------------------
    def init(self, key: jax.Array, hyper: Hyper) -> TrainState:
        k_env, k_td3, k_run = jax.random.split(key, 3)
        env_state = self.env.reset(k_env, hyper.env)
        cfg = self.env.cfg
        example = Transition(
            obs=jnp.zeros((cfg.obs_dim,)),
            action=jnp.zeros((cfg.act_dim,)),
            reward=jnp.zeros(()),
            next_obs=jnp.zeros((cfg.obs_dim,)),
            terminated=jnp.zeros(()),
        )
        return TrainState(
            env=env_state,
            td3=td3_init(k_td3, self.td3_cfg),
            replay=replay_init(self.config.td3.buffer_size, example),
            key=k_run,
            iteration=jnp.zeros((), jnp.int32),
            episodes=jnp.zeros((self.num_envs,), jnp.int32),
        )

    def chunk(self, ts: TrainState, hyper: Hyper, learn) -> tuple[TrainState, ChunkStats]:
        """`config.train.chunk` iterations. learn=False: deterministic actions, no replay
        writes, no updates, and only each environment's first episode is counted."""
        learn = jnp.asarray(learn, bool)

        def body(carry, _):
            return self._iteration(carry, hyper, learn), None

        (ts, stats), _ = jax.lax.scan(
            body, (ts, ChunkStats.zeros()), None, length=self.config.train.chunk
        )
        return ts, stats

    def _iteration(self, carry, hyper: Hyper, learn):
        ts, stats = carry
        t3 = self.config.td3
        k_next, k_explore, k_random, k_update = jax.random.split(ts.key, 4)
        obs = ts.env.obs
        warm = ts.iteration < self.warmup_iterations
        random = jax.random.uniform(
            k_random, (self.num_envs, self.env.cfg.act_dim), minval=-1.0, maxval=1.0
        )
        noisy = td3_explore(ts.td3.actor, obs, k_explore, hyper.td3.explore_noise)
        greedy = td3_act(ts.td3.actor, obs)
        action = jnp.where(learn, jnp.where(warm, random, noisy), greedy)
        env_state = self.env.step(ts.env, action, hyper.env)
        transitions = Transition(
            obs=obs,
            action=action,
            reward=env_state.reward,
            next_obs=env_state.final_obs,  # bootstraps through truncation, not termination
            terminated=env_state.terminated.astype(jnp.float32),
        )
        replay = jax.lax.cond(learn, lambda r: replay_add(r, transitions), lambda r: r, ts.replay)
        ready = learn & ~warm & (replay.size >= t3.batch_size) & (t3.updates_per_iteration > 0)

        def updates(td3_state):
            def one(c, k):
                k_sample, k_td3 = jax.random.split(k)
                batch = replay_sample(replay, k_sample, t3.batch_size)
                if self.batch_sharding is not None:
                    batch = jax.lax.with_sharding_constraint(batch, self.batch_sharding)
                c, info = td3_update(c, batch, k_td3, self.td3_cfg, hyper.td3)
                return c, info

            keys = jax.random.split(k_update, max(t3.updates_per_iteration, 1))
            td3_state, info = jax.lax.scan(one, td3_state, keys)
            return td3_state, jax.tree.map(jnp.sum, info)

        def no_updates(td3_state):
            z = jnp.zeros((), jnp.float32)
            return td3_state, {"critic_loss": z, "actor_loss": z, "q_mean": z, "target_mean": z}

        td3_state, info = jax.lax.cond(ready, updates, no_updates, ts.td3)
        n_upd = jnp.where(ready, float(t3.updates_per_iteration), 0.0)

        m = env_state.metrics
        count = m.done & (learn | (ts.episodes == 0))
        w = count.astype(jnp.float32)
        bins = mass_bins(m.mass).astype(jnp.float32)
        succ = w * m.success
        stats = ChunkStats(
            episodes=stats.episodes + w.sum(),
            successes=stats.successes + succ.sum(),
            returns=stats.returns + (w * m.episode_return).sum(),
            final_dist=stats.final_dist + (w[:, None] * m.dist).sum(0),
            final_norm=stats.final_norm + (w * jnp.linalg.norm(m.dist, axis=-1)).sum(),
            dropped=stats.dropped + (w * m.dropped).sum(),
            diverged=stats.diverged + (w * m.diverged).sum(),
            bin_episodes=stats.bin_episodes + (w[:, None] * bins).sum(0),
            bin_successes=stats.bin_successes + (succ[:, None] * bins).sum(0),
            updates=stats.updates + n_upd,
            critic_loss=stats.critic_loss + info["critic_loss"],
            actor_loss=stats.actor_loss + info["actor_loss"],
            q_mean=stats.q_mean + info["q_mean"],
        )
        ts = TrainState(
            env=env_state,
            td3=td3_state,
            replay=replay,
            key=k_next,
            iteration=ts.iteration + 1,
            episodes=ts.episodes + m.done.astype(jnp.int32),
        )
        return ts, stats

    def eval_start(self, ts: TrainState, key: jax.Array, hyper: Hyper) -> TrainState:
        """Fresh evaluation episodes for the current policy (learning state untouched)."""
        return ts._replace(env=self.env.reset(key, hyper.env), episodes=jnp.zeros_like(ts.episodes))

    @property
    def eval_chunks(self) -> int:
        """Chunks that cover one whole episode of every environment."""
        return math.ceil(self.env.cfg.episode_steps / self.config.train.chunk)


def make_trainer(config: Config, batch_sharding: Any = None) -> Trainer:
    env = vic_env.LiftEnv.create(config.env_config())
    return Trainer(
        config=config, env=env, td3_cfg=config.td3_config(), batch_sharding=batch_sharding
    )
