"""The Brax adapter: vicjax_lift behind brax.envs.Env, and Brax's own PPO trainer on it."""

import functools

import jax
import numpy as np
from brax import envs as brax_envs
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

import vicjax.brax_env  # registers the environments


def test_registered_and_steps():
    env = brax_envs.get_environment("vicjax_lift", control_dt=0.004)
    assert isinstance(env, vicjax.brax_env.VicjaxEnv) and env.config.phase == "lift"
    assert env.observation_size == 6 and env.action_size == 3
    assert brax_envs.get_environment("vicjax_approach").config.phase == "approach"
    # shapes by tracing alone (the PPO test below runs the real thing)
    s = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    s = jax.eval_shape(env.step, s, jax.numpy.zeros(3))
    assert s.obs.shape == (6,) and s.reward.shape == () and s.done.shape == ()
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
    assert np.isfinite(float(metrics.get("training/sps", 0.0)))
