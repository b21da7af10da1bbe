"""The Brax adapter: vicjax_lift behind brax.envs.Env, and Brax's own PPO trainer on it."""

import functools

import jax
import numpy as np
from brax import envs as brax_envs
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

import vicjax.brax_env  # noqa: F401  (registers the environments)


def test_registered_and_steps():
    env = brax_envs.get_environment("vicjax_lift", control_dt=0.004)
    assert env.observation_size == 6 and env.action_size == 3
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    s = jax.jit(env.step)(s, jax.numpy.zeros(3))
    assert s.obs.shape == (6,) and np.isfinite(float(s.reward))
    assert {"success", "dropped", "dist_z", "mass"} <= set(s.metrics)
    assert "truncation" in s.info


def test_brax_ppo_runs_two_tiny_iterations():
    env = brax_envs.get_environment("vicjax_lift", control_dt=0.004, obs="rich")
    steps_seen = []
    make_policy, params, metrics = ppo.train(
        environment=env,
        num_timesteps=8,  # 2 iterations of batch 2 x unroll 2
        num_envs=2,
        episode_length=50,
        batch_size=2,
        num_minibatches=1,
        unroll_length=2,
        num_updates_per_batch=1,
        num_evals=0,
        run_evals=False,
        network_factory=functools.partial(
            ppo_networks.make_ppo_networks,
            policy_hidden_layer_sizes=(8,),
            value_hidden_layer_sizes=(8,),
        ),
        progress_fn=lambda step, m: steps_seen.append(step),
        seed=0,
    )
    policy = make_policy(params, deterministic=True)
    action, _ = policy(jax.numpy.zeros(13), jax.random.PRNGKey(0))
    assert action.shape == (3,) and np.all(np.isfinite(action))
