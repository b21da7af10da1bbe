"""TD3, Twin Delayed DDPG (Fujimoto et al. 2018), in pure JAX (SPEC section 4; thesis
Eq. 2.16-2.19).

This module owns the agent: network construction, the update step (target-policy smoothing,
clipped double-Q target, critic regression, delayed actor and Polyak target updates) and action
selection. It knows nothing about the environment or MuJoCo; data comes in as
``vicjax.replay.Transition`` batches.

Settings are split by how JAX sees them:
- ``TD3Config``: static structure (sizes, delay, flags). Hashable; pass it as a static argument.
- ``TD3Hparams``: floats that may be traced, so one compiled update serves a whole vmapped
  hyperparameter sweep.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from vicjax.nn import Dense, mlp_apply, mlp_init
from vicjax.optim import AdamState, adam, apply_updates
from vicjax.replay import Transition

MLPParams = tuple[Dense, ...]


class TD3Config(NamedTuple):
    """Static TD3 settings (hashable Python values; thesis sizes by default)."""

    obs_dim: int
    act_dim: int
    actor_hidden: tuple[int, ...] = (256, 256, 256, 256)
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    policy_delay: int = 3
    reward_norm: bool = False
    max_grad_norm: float | None = None


class TD3Hparams(NamedTuple):
    """Traced TD3 hyperparameters (Python floats or float32 arrays; thesis values by default).

    ``target_noise`` is sigma and ``target_noise_clip`` is c of the target-policy smoothing
    (thesis Eq. 2.16); ``explore_noise`` is the std of the behaviour-policy noise, used by callers
    of ``td3_explore``. ``preact_cost`` weighs the actor's saturation penalty on the tanh's
    inputs beyond ``preact_bound`` (see ``td3_update``; 0: the plain TD3 actor loss).
    """

    actor_lr: float | jax.Array = 3e-5
    critic_lr: float | jax.Array = 3e-5
    gamma: float | jax.Array = 0.9
    tau: float | jax.Array = 0.01
    target_noise: float | jax.Array = 0.1
    target_noise_clip: float | jax.Array = 0.2
    explore_noise: float | jax.Array = 0.1
    preact_cost: float | jax.Array = 0.0
    preact_bound: float | jax.Array = 2.0


class TD3State(NamedTuple):
    """All learnable state. ``critic_opt`` is one Adam over the pair (critic1, critic2);
    ``step`` is the int32 number of ``td3_update`` calls done."""

    actor: MLPParams
    critic1: MLPParams
    critic2: MLPParams
    actor_target: MLPParams
    critic1_target: MLPParams
    critic2_target: MLPParams
    actor_opt: AdamState
    critic_opt: AdamState
    step: jax.Array


def td3_act(actor_params: MLPParams, obs: jax.Array) -> jax.Array:
    """Deterministic policy pi(s) in [-1, 1]^act_dim, for any leading batch shape."""
    return mlp_apply(actor_params, obs, final_activation=jnp.tanh)


def td3_explore(
    actor_params: MLPParams, obs: jax.Array, key: jax.Array, noise_std: float | jax.Array
) -> jax.Array:
    """Behaviour policy clip(pi(s) + N(0, noise_std^2), -1, 1)."""
    a = td3_act(actor_params, obs)
    noise = noise_std * jax.random.normal(key, a.shape, a.dtype)
    return jnp.clip(a + noise, -1.0, 1.0)


def q_value(critic_params: MLPParams, obs: jax.Array, action: jax.Array) -> jax.Array:
    """Q(s, a) with shape obs.shape[:-1] (the critic's scalar output axis is dropped)."""
    x = jnp.concatenate([obs, action], axis=-1)
    return mlp_apply(critic_params, x)[..., 0]


def target_action(
    actor_target_params: MLPParams, next_obs: jax.Array, key: jax.Array, hp: TD3Hparams
) -> jax.Array:
    """Smoothed target action a' = clip(pi'(s') + clip(sigma eps, -c, c), -1, 1), eps ~ N(0, I)
    (SPEC section 4 / thesis Eq. 2.16)."""
    a = td3_act(actor_target_params, next_obs)
    eps = jax.random.normal(key, a.shape, a.dtype)
    noise = jnp.clip(hp.target_noise * eps, -hp.target_noise_clip, hp.target_noise_clip)
    return jnp.clip(a + noise, -1.0, 1.0)


def _polyak(online: MLPParams, target: MLPParams, tau: float | jax.Array) -> MLPParams:
    return jax.tree.map(lambda p, t: (tau * p + (1.0 - tau) * t).astype(t.dtype), online, target)


def td3_init(key: jax.Array, cfg: TD3Config) -> TD3State:
    """Fresh agent: tanh actor obs -> act_dim, two critics concat(obs, action) -> scalar, targets
    equal to the online networks, zeroed Adam states."""
    actor_sizes = (cfg.obs_dim, *cfg.actor_hidden, cfg.act_dim)
    critic_sizes = (cfg.obs_dim + cfg.act_dim, *cfg.critic_hidden, 1)
    return _td3_init_jit(key, tuple(actor_sizes), tuple(critic_sizes))


# Static on the layer sizes only, so configs that differ in other fields share one compilation.
@partial(jax.jit, static_argnums=(1, 2))
def _td3_init_jit(
    key: jax.Array, actor_sizes: tuple[int, ...], critic_sizes: tuple[int, ...]
) -> TD3State:
    k_actor, k_critic1, k_critic2 = jax.random.split(key, 3)
    actor = mlp_init(k_actor, actor_sizes)
    critic1 = mlp_init(k_critic1, critic_sizes)
    critic2 = mlp_init(k_critic2, critic_sizes)
    # Targets are copies, not aliases, so the whole state can be donated to a jitted update.
    actor_target, critic1_target, critic2_target = jax.tree.map(jnp.copy, (actor, critic1, critic2))
    # Adam's init depends on neither its hyperparameters nor clipping: any lr gives this state.
    opt = adam(0.0)
    return TD3State(
        actor=actor,
        critic1=critic1,
        critic2=critic2,
        actor_target=actor_target,
        critic1_target=critic1_target,
        critic2_target=critic2_target,
        actor_opt=opt.init(actor),
        critic_opt=opt.init((critic1, critic2)),
        step=jnp.zeros((), jnp.int32),
    )


def td3_target(
    state: TD3State, batch: Transition, key: jax.Array, cfg: TD3Config, hp: TD3Hparams
) -> jax.Array:
    """The critics' regression target y, shape (B,), with no gradient (SPEC section 4 / thesis
    Eq. 2.16-2.17)::

        a' = clip(pi'(s') + clip(sigma eps, -c, c), -1, 1),         eps ~ N(0, I)
        y  = r + gamma (1 - terminated) min(Q1'(s', a'), Q2'(s', a'))

    with the target networks pi', Q1', Q2' and r standardised over the batch first,
    (r - mean r) / (std r + 1e-6), if ``cfg.reward_norm``. ``key`` is passed unchanged to
    ``target_action``, so it alone draws eps. ``td3_update`` regresses on exactly this y.
    """
    reward = batch.reward.astype(jnp.float32)
    if cfg.reward_norm:
        # Per-batch standardisation as in the thesis's training script (Listing 1, line 283).
        reward = (reward - jnp.mean(reward)) / (jnp.std(reward) + 1e-6)

    # Clipped double-Q target, SPEC section 4 / thesis Eq. 2.16-2.17.
    a_next = target_action(state.actor_target, batch.next_obs, key, hp)
    q1_next = q_value(state.critic1_target, batch.next_obs, a_next)
    q2_next = q_value(state.critic2_target, batch.next_obs, a_next)
    not_done = 1.0 - batch.terminated.astype(jnp.float32)
    return jax.lax.stop_gradient(reward + hp.gamma * not_done * jnp.minimum(q1_next, q2_next))


def td3_update(
    state: TD3State, batch: Transition, key: jax.Array, cfg: TD3Config, hp: TD3Hparams
) -> tuple[TD3State, dict[str, jax.Array]]:
    """One TD3 update on a batch (obs (B, obs_dim), action (B, act_dim), reward (B,),
    next_obs (B, obs_dim), terminated (B,)). ``key`` feeds the target-policy smoothing noise
    (it is passed unchanged to ``td3_target``).

    SPEC section 4 / thesis Eq. 2.16-2.19::

        a' = clip(pi'(s') + clip(sigma eps, -c, c), -1, 1),         eps ~ N(0, I)
        y  = r + gamma (1 - terminated) min(Q1'(s', a'), Q2'(s', a'))   (no gradient)
        L  = mean((Q1(s, a) - y)^2) + mean((Q2(s, a) - y)^2)

    with r standardised over the batch first if ``cfg.reward_norm``. Critics step every call;
    the actor (loss -mean Q1(s, pi(s)) + preact_cost mean sum_j max(|u_j| - preact_bound, 0)^2,
    pi = tanh(u); the second term, 0 by default, keeps u where tanh still has a gradient: in
    float32 tanh'(u) is exactly 0 beyond |u| ~ 9, and an actor pushed there early stays at the
    bound whatever the critic says, since Adam cannot scale up a zero) and the Polyak updates
    theta' <- tau theta + (1 - tau) theta' of all three targets happen only when
    (step + 1) % policy_delay == 0, selected with ``lax.cond`` so one trace serves every step
    (the actor's Adam state does not advance on the other steps).
    y is ``td3_target(state, batch, key, cfg, hp)``.

    Metrics (float32 scalars): ``critic_loss`` L, ``q_mean`` mean Q1(s, a), ``target_mean``
    mean y, ``actor_loss`` (0 when the actor did not update) and ``actor_updates`` (1 when the
    delayed actor / target update ran in this call, else 0), so the mean actor loss over summed
    metrics is sum(actor_loss) / sum(actor_updates).

    Jit with ``cfg`` static; ``state``, ``batch``, ``key`` and ``hp`` may all be traced.
    """
    if cfg.policy_delay < 1:
        raise ValueError(f"policy_delay must be >= 1, got {cfg.policy_delay}")
    critic_opt = adam(hp.critic_lr, max_grad_norm=cfg.max_grad_norm)
    actor_opt = adam(hp.actor_lr, max_grad_norm=cfg.max_grad_norm)

    y = td3_target(state, batch, key, cfg, hp)

    # Both critics regress to the same y, thesis Eq. 2.18-2.19.
    def critic_loss_fn(critics: tuple[MLPParams, MLPParams]) -> tuple[jax.Array, jax.Array]:
        q1 = q_value(critics[0], batch.obs, batch.action)
        q2 = q_value(critics[1], batch.obs, batch.action)
        loss = jnp.mean(jnp.square(q1 - y)) + jnp.mean(jnp.square(q2 - y))
        return loss, q1

    (critic_loss, q1), critic_grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(
        (state.critic1, state.critic2)
    )
    critic_updates, critic_opt_state = critic_opt.update(critic_grads, state.critic_opt)
    critic1, critic2 = apply_updates((state.critic1, state.critic2), critic_updates)

    step = state.step + jnp.int32(1)
    # As in the reference TD3 code, the actor ascends the freshly updated Q1.
    policy_operands = (
        state.actor,
        state.actor_opt,
        state.actor_target,
        state.critic1_target,
        state.critic2_target,
    )

    def delayed_update(ops):
        actor, opt_state, actor_t, critic1_t, critic2_t = ops

        def actor_loss_fn(actor_params: MLPParams) -> jax.Array:
            u = mlp_apply(actor_params, batch.obs)  # the tanh's inputs
            q = q_value(critic1, batch.obs, jnp.tanh(u))
            excess = jnp.maximum(jnp.abs(u) - hp.preact_bound, 0.0)
            return -jnp.mean(q) + hp.preact_cost * jnp.mean(jnp.sum(jnp.square(excess), -1))

        actor_loss, actor_grads = jax.value_and_grad(actor_loss_fn)(actor)
        actor_updates, opt_state = actor_opt.update(actor_grads, opt_state)
        actor = apply_updates(actor, actor_updates)
        actor_t = _polyak(actor, actor_t, hp.tau)
        critic1_t = _polyak(critic1, critic1_t, hp.tau)
        critic2_t = _polyak(critic2, critic2_t, hp.tau)
        return (actor, opt_state, actor_t, critic1_t, critic2_t), actor_loss.astype(jnp.float32)

    def skip(ops):
        return ops, jnp.zeros((), jnp.float32)

    delayed = step % cfg.policy_delay == 0
    (actor, actor_opt_state, actor_t, critic1_t, critic2_t), actor_loss = jax.lax.cond(
        delayed, delayed_update, skip, policy_operands
    )

    new_state = state._replace(
        actor=actor,
        critic1=critic1,
        critic2=critic2,
        actor_target=actor_t,
        critic1_target=critic1_t,
        critic2_target=critic2_t,
        actor_opt=actor_opt_state,
        critic_opt=critic_opt_state,
        step=step,
    )
    metrics = {
        "critic_loss": critic_loss,
        "actor_loss": actor_loss,
        "q_mean": jnp.mean(q1),
        "target_mean": jnp.mean(y),
        # actor_loss is 0 on the non-delayed calls: a caller summing metrics over updates
        # divides the summed actor_loss by the summed actor_updates, not by the update count.
        "actor_updates": delayed.astype(jnp.float32),
    }
    return new_state, metrics
