"""Tests for vicjax.td3: probe tasks with known answers, the target and update equations,
delayed updates and their metrics, tracing, seeding.

Data are drawn and checked with NumPy and the jitted functions are shared between tests: on CPU
compilation, not arithmetic, dominates the run time.
"""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax.nn import Dense
from vicjax.replay import Transition
from vicjax.td3 import (
    TD3Config,
    TD3Hparams,
    TD3State,
    q_value,
    target_action,
    td3_act,
    td3_explore,
    td3_init,
    td3_target,
    td3_update,
)

OBS_DIM, ACT_DIM, BATCH = 3, 1, 64
N_EVAL = 1024  # one evaluation size throughout, so the jitted act / q_value compile once
SMALL = TD3Config(
    obs_dim=OBS_DIM, act_dim=ACT_DIM, actor_hidden=(64, 64), critic_hidden=(64, 64), policy_delay=3
)
# The probe tasks. Same layer sizes as SMALL, so both share the compiled init.
PROBE = SMALL._replace(policy_delay=2)

update = jax.jit(td3_update, static_argnames="cfg")
target_fn = jax.jit(td3_target, static_argnames="cfg")
act = jax.jit(td3_act)
q_fn = jax.jit(q_value)


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def leaves_equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))


def leaves_all_differ(a, b):
    """Every array of the pytree changed (a network that moved moved in every layer)."""
    return all(not np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))


def neg_sq(a):
    return -(a**2).sum(-1)


def random_batch(seed, cfg, reward_fn, terminated, batch_size=BATCH):
    """Random (s, a, s') with s, a, s' ~ U[-1, 1] (like normalised observations) and
    r = reward_fn(a). ``batch_size`` may be a tuple, e.g. (n_updates, B) for a whole run."""
    shape = (batch_size,) if isinstance(batch_size, int) else tuple(batch_size)
    rng = np.random.default_rng(seed)

    def uniform(dim):
        return rng.uniform(-1.0, 1.0, size=(*shape, dim)).astype(np.float32)

    obs, action, next_obs = uniform(cfg.obs_dim), uniform(cfg.act_dim), uniform(cfg.obs_dim)
    return Transition(
        obs=obs,
        action=action,
        reward=np.asarray(reward_fn(action), np.float32),
        next_obs=next_obs,
        terminated=np.full(shape, terminated, np.float32),
    )


@partial(jax.jit, static_argnames="cfg")
def _train(state, batches, keys, cfg, hp):
    def body(state, xs):
        batch, key = xs
        return td3_update(state, batch, key, cfg, hp)

    return jax.lax.scan(body, state, (batches, keys))


def train(cfg, hp, reward_fn, terminated, n_updates, batch_size=128, seed=0):
    """n_updates TD3 updates on fresh random batches, all inside one lax.scan. Init and key
    splitting stay outside the scanned jit, where their compilations are shared."""
    k_init, k_updates = jax.random.split(jax.random.key(seed))
    batches = random_batch(seed, cfg, reward_fn, terminated, (n_updates, batch_size))
    state = td3_init(k_init, cfg)
    return _train(state, batches, jax.random.split(k_updates, n_updates), cfg=cfg, hp=hp)


def test_init_structure():
    # thesis sizes by default; eval_shape checks them without compiling the init
    shapes = jax.eval_shape(
        partial(td3_init, cfg=TD3Config(obs_dim=5, act_dim=3)), jax.random.key(0)
    )
    assert [layer.w.shape for layer in shapes.actor] == [(5, 256)] + [(256, 256)] * 3 + [(256, 3)]
    assert [layer.w.shape for layer in shapes.critic1] == [
        (8, 256),
        (256, 256),
        (256, 256),
        (256, 1),
    ]
    assert jax.tree.structure(shapes.critic2_target) == jax.tree.structure(shapes.critic1)

    state = td3_init(jax.random.key(0), SMALL)
    assert isinstance(state, TD3State)
    assert leaves_equal(state.actor, state.actor_target)
    assert leaves_equal(state.critic1, state.critic1_target)
    assert leaves_equal(state.critic2, state.critic2_target)
    assert leaves_all_differ(state.critic1, state.critic2)
    assert state.step.dtype == jnp.int32 and int(state.step) == 0
    assert int(state.actor_opt.count) == 0 and int(state.critic_opt.count) == 0
    assert leaves_equal(
        state.critic_opt.mu, jax.tree.map(np.zeros_like, (state.critic1, state.critic2))
    )
    # targets are separate buffers, so the state can be donated
    assert (
        state.actor[0].w.unsafe_buffer_pointer() != state.actor_target[0].w.unsafe_buffer_pointer()
    )
    obs = np.random.default_rng(1).uniform(-1, 1, size=(BATCH, OBS_DIM)).astype(np.float32)
    a = np.asarray(act(state.actor, obs))
    assert a.shape == (BATCH, ACT_DIM) and np.max(np.abs(a)) <= 1.0
    assert q_fn(state.critic1, obs, a).shape == (BATCH,)
    assert act(state.actor, obs[0]).shape == (ACT_DIM,)


def test_probe_constant_reward_value():
    """(a) r = 1, never terminal: Q = r / (1 - gamma) = 2 for gamma = 0.5."""
    hp = TD3Hparams(actor_lr=1e-3, critic_lr=3e-3, gamma=0.5, tau=0.1)
    ones = lambda a: np.ones(a.shape[:-1])  # noqa: E731
    state, metrics = train(PROBE, hp, ones, 0.0, n_updates=2000)
    test = random_batch(99, PROBE, ones, 0.0, N_EVAL)
    for critic in (state.critic1, state.critic2):
        q = np.asarray(q_fn(critic, test.obs, test.action))
        assert abs(np.mean(q) - 2.0) < 0.05 * 2.0
        assert np.max(np.abs(q - 2.0)) < 0.1 * 2.0
    assert abs(float(metrics["target_mean"][-1]) - 2.0) < 0.1
    assert np.all(np.isfinite(np.asarray(metrics["critic_loss"])))


def test_probe_terminal_bandit_actor():
    """(b) one-step task (terminated = 1), r = -(a - 0.3)^2: the actor converges to 0.3."""
    hp = TD3Hparams(actor_lr=1e-3, critic_lr=3e-3, gamma=0.9, tau=0.05)
    state, metrics = train(PROBE, hp, lambda a: -((a - 0.3) ** 2).sum(-1), 1.0, n_updates=2000)
    obs = np.random.default_rng(7).uniform(-1, 1, size=(N_EVAL, OBS_DIM)).astype(np.float32)
    a = np.asarray(act(state.actor, obs))
    # over seeds 0-5 the mean lands within 0.035 of 0.3 and the worst state within 0.09
    assert abs(np.mean(a) - 0.3) < 0.05
    # the optimum does not depend on s; a loose bound on the spread catches a broken actor
    assert np.max(np.abs(a - 0.3)) < 0.15
    assert np.all(np.isfinite(np.asarray(metrics["actor_loss"])))
    # inside a scanned run too, the actor updates on every second call and only there
    actor_updates = np.asarray(metrics["actor_updates"])
    assert actor_updates.sum() == 1000
    np.testing.assert_array_equal(actor_updates == 1.0, np.asarray(metrics["actor_loss"]) != 0.0)


def test_target_noise_is_clipped():
    """(c) with a huge sigma the smoothing perturbation never exceeds c, and a' stays in
    [-1, 1]."""
    state = td3_init(jax.random.key(0), SMALL)
    hp = TD3Hparams(target_noise=100.0, target_noise_clip=0.2)
    next_obs = np.random.default_rng(1).uniform(-1, 1, (N_EVAL, OBS_DIM)).astype(np.float32)
    smooth = jax.jit(target_action)
    policy = np.asarray(act(state.actor_target, next_obs))
    delta = np.asarray(smooth(state.actor_target, next_obs, jax.random.key(2), hp)) - policy
    assert np.max(np.abs(delta)) <= 0.2 + 1e-6
    # with sigma = 100 almost every draw is clipped to exactly +-c, with both signs
    assert np.mean(np.isclose(np.abs(delta), 0.2, atol=1e-6)) > 0.99
    assert np.any(delta > 0) and np.any(delta < 0)

    # an actor saturated at +1: the final clip to the action box applies as well
    last = state.actor_target[-1]
    saturated = (*state.actor_target[:-1], Dense(w=last.w, b=last.b + 20.0))
    smoothed = np.asarray(smooth(saturated, next_obs, jax.random.key(3), hp))
    assert np.max(smoothed) <= 1.0 and np.min(smoothed) >= 0.8 - 1e-6

    # zero noise gives the plain target policy
    quiet = hp._replace(target_noise=0.0)
    np.testing.assert_array_equal(
        smooth(state.actor_target, next_obs, jax.random.key(4), quiet), policy
    )


def test_explore():
    state = td3_init(jax.random.key(0), SMALL)
    obs = np.random.default_rng(1).uniform(-1, 1, (N_EVAL, OBS_DIM)).astype(np.float32)
    explore = jax.jit(td3_explore)
    a = np.asarray(explore(state.actor, obs, jax.random.key(2), 0.5))
    assert a.shape == (N_EVAL, ACT_DIM)
    assert np.max(np.abs(a)) <= 1.0
    # pi(s) is near 0 at init, so clipping to [-1, 1] shrinks the std only a little
    assert 0.4 < np.std(a - np.asarray(act(state.actor, obs))) < 0.5
    np.testing.assert_array_equal(
        explore(state.actor, obs, jax.random.key(2), 0.0), act(state.actor, obs)
    )


def test_delayed_policy_and_target_updates():
    """(d) policy_delay = 3: the actor, its Adam state and the three targets move on steps 3
    and 6 only; the critics move every step."""
    state = td3_init(jax.random.key(0), SMALL)
    hp = TD3Hparams(actor_lr=1e-3, critic_lr=1e-3)
    keys = jax.random.split(jax.random.key(1), 6)
    for step in range(1, 7):
        batch = random_batch(step, SMALL, neg_sq, 0.0)
        new, metrics = update(state, batch, keys[step - 1], cfg=SMALL, hp=hp)
        assert int(new.step) == step
        assert int(new.critic_opt.count) == step
        assert leaves_all_differ(new.critic1, state.critic1)
        assert leaves_all_differ(new.critic2, state.critic2)
        new_targets = (new.actor_target, new.critic1_target, new.critic2_target)
        old_targets = (state.actor_target, state.critic1_target, state.critic2_target)
        if step % 3 == 0:
            assert int(new.actor_opt.count) == step // 3
            assert leaves_all_differ(new.actor, state.actor)
            assert leaves_all_differ(new.actor_opt.mu, state.actor_opt.mu)
            for new_t, old_t in zip(new_targets, old_targets, strict=True):
                assert leaves_all_differ(new_t, old_t)
            assert float(metrics["actor_loss"]) != 0.0
            assert float(metrics["actor_updates"]) == 1.0
        else:
            assert int(new.actor_opt.count) == (step - 1) // 3
            assert leaves_equal(new.actor, state.actor)
            assert leaves_equal(new.actor_opt, state.actor_opt)
            assert leaves_equal(new_targets, old_targets)
            assert float(metrics["actor_loss"]) == 0.0
            assert float(metrics["actor_updates"]) == 0.0
        assert set(metrics) == {
            "critic_loss",
            "actor_loss",
            "q_mean",
            "target_mean",
            "actor_updates",
        }
        for value in metrics.values():
            assert value.shape == () and np.isfinite(float(value))
        state = new


def test_update_equations():
    """y, the critic loss and the Polyak step match a direct evaluation of thesis Eq. 2.16-2.19
    (target noise off, so a' = pi'(s'))."""
    hp = TD3Hparams(actor_lr=1e-3, critic_lr=1e-3, tau=0.25, gamma=0.7, target_noise=0.0)
    state = td3_init(jax.random.key(0), SMALL)
    # targets that differ from the online nets, and a step that is a delayed one
    state = state._replace(
        critic1_target=jax.tree.map(lambda x: x * 0.5, state.critic1_target),
        actor_target=jax.tree.map(lambda x: x + 0.01, state.actor_target),
        step=jnp.int32(2),
    )
    batch = random_batch(1, SMALL, lambda a: a[..., 0], 0.0)
    batch = batch._replace(terminated=(np.arange(BATCH) % 2).astype(np.float32))
    new, metrics = update(state, batch, jax.random.key(2), cfg=SMALL, hp=hp)

    a_next = np.asarray(act(state.actor_target, batch.next_obs))
    q1_next = np.asarray(q_fn(state.critic1_target, batch.next_obs, a_next))
    q2_next = np.asarray(q_fn(state.critic2_target, batch.next_obs, a_next))
    y = batch.reward + 0.7 * (1.0 - batch.terminated) * np.minimum(q1_next, q2_next)
    q1 = np.asarray(q_fn(state.critic1, batch.obs, batch.action))
    q2 = np.asarray(q_fn(state.critic2, batch.obs, batch.action))
    np.testing.assert_allclose(float(metrics["target_mean"]), np.mean(y), rtol=1e-5)
    np.testing.assert_allclose(
        float(metrics["critic_loss"]), np.mean((q1 - y) ** 2) + np.mean((q2 - y) ** 2), rtol=1e-5
    )
    np.testing.assert_allclose(float(metrics["q_mean"]), np.mean(q1), rtol=1e-5, atol=1e-7)
    # the actor loss is -mean Q1(s, pi(s)) with the freshly updated critic 1
    np.testing.assert_allclose(
        float(metrics["actor_loss"]),
        -np.mean(np.asarray(q_fn(new.critic1, batch.obs, act(state.actor, batch.obs)))),
        rtol=1e-5,
    )
    # Polyak with the freshly updated online nets
    for online, old_t, new_t in (
        (new.actor, state.actor_target, new.actor_target),
        (new.critic1, state.critic1_target, new.critic1_target),
        (new.critic2, state.critic2_target, new.critic2_target),
    ):
        for p, t, n in zip(leaves(online), leaves(old_t), leaves(new_t), strict=True):
            np.testing.assert_allclose(n, 0.25 * p + 0.75 * t, rtol=1e-5, atol=1e-7)


def scaled_last_layer(net, scale):
    last = net[-1]
    return (*net[:-1], Dense(w=last.w * scale, b=last.b * scale))


def moved_target_state():
    """Online and target networks from two different inits, every last layer scaled by 500.

    At init pi(s) and Q are about 3e-3 and the targets equal the online nets, so a bug that
    swaps a target for an online net, drops the smoothing or mis-scales the reward changes y by
    about as little as the tolerance. Here pi' ~ 0.3 (up to 0.9) and Q, Q' ~ 1, each target net
    gives clearly different outputs from its online net, and Q1' and Q2' overlap, so each is the
    minimum in y for about half the rows (with key 1, say, Q1' < Q2' everywhere and a bug in
    Q2' would never show).
    """
    online = td3_init(jax.random.key(0), SMALL)
    other = td3_init(jax.random.key(3), SMALL)
    nets = {}
    for name in ("actor", "critic1", "critic2"):
        nets[name] = scaled_last_layer(getattr(online, name), 500.0)
        nets[name + "_target"] = scaled_last_layer(getattr(other, name), 500.0)
    return online._replace(**nets)


# sigma = c: |sigma eps| > c, i.e. the noise clip is active, for P(|eps| > 1) = 32% of draws
SMOOTH_HP = TD3Hparams(gamma=0.7, target_noise=0.5, target_noise_clip=0.5)


def np_target(state, batch, key, hp, reward_norm):
    """y of thesis Eq. 2.16-2.17 combined in NumPy (float64) from the networks' outputs. eps is
    drawn as ``target_action`` draws it: ``jax.random.normal`` on the key td3_update is given.
    Also returns the parts of y, to check the test's power."""
    r = batch.reward.astype(np.float64)
    if reward_norm:
        r = (r - np.mean(r)) / (np.std(r) + 1e-6)
    pi = np.asarray(act(state.actor_target, batch.next_obs))
    eps = np.asarray(jax.random.normal(key, pi.shape, jnp.float32), np.float64)
    sigma, c = float(hp.target_noise), float(hp.target_noise_clip)
    a_next = np.clip(pi + np.clip(sigma * eps, -c, c), -1.0, 1.0).astype(np.float32)
    q1 = np.asarray(q_fn(state.critic1_target, batch.next_obs, a_next), np.float64)
    q2 = np.asarray(q_fn(state.critic2_target, batch.next_obs, a_next), np.float64)
    y = r + float(hp.gamma) * (1.0 - batch.terminated) * np.minimum(q1, q2)
    return y, {"noise_clipped": np.abs(sigma * eps) > c, "pi": pi, "q1": q1, "q2": q2}


def check_update_regresses_on(state, batch, key, cfg, hp, y):
    """td3_update's critic loss and target mean are those of the NumPy target y: catches a bug
    inside td3_update itself (one that does not go through td3_target)."""
    _, metrics = update(state, batch, key, cfg=cfg, hp=hp)
    q1 = np.asarray(q_fn(state.critic1, batch.obs, batch.action), np.float64)
    q2 = np.asarray(q_fn(state.critic2, batch.obs, batch.action), np.float64)
    np.testing.assert_allclose(
        float(metrics["critic_loss"]), np.mean((q1 - y) ** 2) + np.mean((q2 - y) ** 2), rtol=1e-5
    )
    np.testing.assert_allclose(float(metrics["target_mean"]), np.mean(y), rtol=1e-5, atol=1e-6)


def test_smoothed_target_equation():
    """y = r + gamma (1 - d) min(Q1'(s', a'), Q2'(s', a')) with the smoothed
    a' = clip(pi'(s') + clip(sigma eps, -c, c), -1, 1), element by element, from td3_target and
    through td3_update's critic loss. Catches dropping the smoothing (or its noise clip), and
    evaluating the target with the online actor or critics instead of the target ones."""
    state = moved_target_state()
    batch = random_batch(3, SMALL, lambda a: a[..., 0], 0.0)
    batch = batch._replace(terminated=(np.arange(BATCH) % 2).astype(np.float32))
    key = jax.random.key(5)
    y, parts = np_target(state, batch, key, SMOOTH_HP, reward_norm=False)

    # The test's power: the noise clip is active for a good fraction of draws, each target
    # critic is the minimum on a good fraction of the bootstrapped rows, and the unsmoothed
    # target and the one from the online nets are both far from y (atol 1e-5 below).
    assert 0.15 < np.mean(parts["noise_clipped"]) < 0.5
    live = batch.terminated == 0.0
    assert 0.25 < np.mean((parts["q1"] < parts["q2"])[live]) < 0.75
    a_online = np.asarray(act(state.actor, batch.next_obs))
    for actor_out, c1, c2, what in (
        (parts["pi"], state.critic1_target, state.critic2_target, "no smoothing"),
        (a_online, state.critic1, state.critic2, "online nets"),
    ):
        q = np.minimum(q_fn(c1, batch.next_obs, actor_out), q_fn(c2, batch.next_obs, actor_out))
        wrong = batch.reward + 0.7 * (1.0 - batch.terminated) * np.asarray(q)
        assert np.mean(np.abs(wrong - y)[live]) > 1e-2, what
    assert np.std(y) > 0.3  # Q of order 1, not 3e-3

    np.testing.assert_allclose(
        target_fn(state, batch, key, cfg=SMALL, hp=SMOOTH_HP), y, rtol=1e-5, atol=1e-5
    )
    check_update_regresses_on(state, batch, key, SMALL, SMOOTH_HP, y)


def test_reward_norm_elementwise():
    """With reward_norm, the reward in y is (r - mean r) / (std r + 1e-6) element by element, on
    rewards with std about 50 and mean 20. Catches normalising without dividing by the std, or
    dividing by the variance: on the batch mean (target_mean) all three read 0."""
    cfg = SMALL._replace(reward_norm=True)
    state = moved_target_state()
    batch = random_batch(4, cfg, lambda a: a[..., 0], 0.0)
    reward = np.random.default_rng(4).normal(20.0, 50.0, BATCH).astype(np.float32)
    # terminal rows: y is the normalised reward itself; live rows add the bootstrap
    batch = batch._replace(reward=reward, terminated=(np.arange(BATCH) % 2).astype(np.float32))
    assert 30.0 < np.std(reward) < 70.0  # far from 1, so std, 1 and std^2 are all far apart
    key = jax.random.key(6)
    y, _ = np_target(state, batch, key, SMOOTH_HP, reward_norm=True)

    got = np.asarray(target_fn(state, batch, key, cfg=cfg, hp=SMOOTH_HP))
    done = batch.terminated == 1.0
    expected_r = (reward - np.mean(reward, dtype=np.float64)) / (
        np.std(reward, dtype=np.float64) + 1e-6
    )
    np.testing.assert_allclose(got[done], expected_r[done], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got, y, rtol=1e-5, atol=1e-5)
    check_update_regresses_on(state, batch, key, cfg, SMOOTH_HP, y)


def test_actor_updates_metric():
    """Over policy_delay consecutive updates exactly one reports actor_updates = 1 with a
    nonzero actor_loss, the others 0 and 0, so sum(actor_loss) / sum(actor_updates) is the
    mean actor loss. Catches a flag that is always 1 (or never): a caller would then average
    actor_loss over all updates and read 1 / policy_delay of it."""
    # start mid-cycle (step 1), so the delayed update is neither the first nor the last call
    state = td3_init(jax.random.key(0), SMALL)._replace(step=jnp.int32(1))
    hp = TD3Hparams(actor_lr=1e-3, critic_lr=1e-3)
    keys = jax.random.split(jax.random.key(1), SMALL.policy_delay)
    history = []
    for i in range(SMALL.policy_delay):
        state, metrics = update(
            state, random_batch(10 + i, SMALL, neg_sq, 0.0), keys[i], cfg=SMALL, hp=hp
        )
        assert metrics["actor_updates"].dtype == jnp.float32
        history.append((float(metrics["actor_updates"]), float(metrics["actor_loss"])))
    flags, losses = np.array(history).T
    np.testing.assert_array_equal(flags, [0.0, 1.0, 0.0])  # steps 2, 3, 4: only 3 is delayed
    np.testing.assert_array_equal(losses != 0.0, flags == 1.0)
    assert losses.sum() / flags.sum() == losses[1]


def test_terminal_cuts_bootstrap():
    """terminated = 1: y = r, whatever the target critics say."""
    batch = random_batch(1, SMALL, lambda a: 5.0 + 3.0 * a[..., 0], 1.0)
    state = td3_init(jax.random.key(0), SMALL)
    state = state._replace(critic1_target=jax.tree.map(lambda x: x + 1.0, state.critic1_target))
    _, metrics = update(state, batch, jax.random.key(2), cfg=SMALL, hp=TD3Hparams())
    np.testing.assert_allclose(float(metrics["target_mean"]), np.mean(batch.reward), rtol=1e-6)


def test_update_traces_once():
    """(e) jitted with cfg static, 5 calls with different batches, keys and hparams values
    trace td3_update exactly once (with the state donated, as a training loop would)."""
    traces = []

    def counted(state, batch, key, cfg, hp):
        traces.append(None)  # a Python side effect runs only while tracing
        return td3_update(state, batch, key, cfg, hp)

    # reward_norm on, to test it too: on terminal batches y is then the standardised reward
    cfg = SMALL._replace(reward_norm=True)
    counted_update = jax.jit(counted, static_argnames="cfg", donate_argnums=0)
    state = td3_init(jax.random.key(0), cfg)
    keys = jax.random.split(jax.random.key(1), 5)
    for i in range(5):
        hp = TD3Hparams(*(np.float32(v * (1.0 + 0.1 * i)) for v in TD3Hparams()))
        terminal = i % 2 == 1
        batch = random_batch(i, cfg, lambda a: 5.0 + 3.0 * a[..., 0], float(terminal))
        state, metrics = counted_update(state, batch, keys[i], cfg=cfg, hp=hp)
        assert all(np.isfinite(float(v)) for v in metrics.values())
        if terminal:
            np.testing.assert_allclose(float(metrics["target_mean"]), 0.0, atol=1e-5)
    jax.block_until_ready(state)
    assert len(traces) == 1
    assert int(state.step) == 5 and int(state.actor_opt.count) == 1


def test_vmap_over_hparams_matches_separate_runs():
    """A sweep vmaps the update over traced hyperparameters (here both learning rates); the
    update is a delayed one, so the actor's lr matters too."""
    state = td3_init(jax.random.key(0), SMALL)._replace(step=jnp.int32(2))
    batch = random_batch(1, SMALL, neg_sq, 0.0)
    key = jax.random.key(2)
    lrs = np.array([1e-4, 1e-2], np.float32)

    def one(lr):
        return td3_update(state, batch, key, SMALL, TD3Hparams(actor_lr=lr, critic_lr=lr))[0]

    batched = jax.jit(jax.vmap(one))(lrs)
    for i in range(2):
        lr = float(lrs[i])
        single, _ = update(state, batch, key, cfg=SMALL, hp=TD3Hparams(actor_lr=lr, critic_lr=lr))
        # atol: 0.1% of one Adam step of the larger lr. Parameters whose gradient is about eps
        # (dead units) amplify float32 reduction-order differences between vmap and no vmap.
        for b, s in zip(leaves(batched), leaves(single), strict=True):
            np.testing.assert_allclose(b[i], s, rtol=1e-5, atol=1e-5)
    assert not np.allclose(batched.actor[0].w[0], batched.actor[0].w[1])
    assert not np.allclose(batched.critic1[0].w[0], batched.critic1[0].w[1])


def test_seeds_and_determinism():
    """(f) different seeds give different nets; one seed gives bitwise identical states after
    several updates."""
    a = td3_init(jax.random.key(0), SMALL)
    b = td3_init(jax.random.key(1), SMALL)
    for net in ("actor", "critic1", "critic2"):
        assert leaves_all_differ(getattr(a, net), getattr(b, net))

    hp = TD3Hparams(actor_lr=1e-3, critic_lr=1e-3)

    def run(seed):
        state = td3_init(jax.random.key(seed), SMALL)
        for i, k in enumerate(jax.random.split(jax.random.key(seed + 100), 4)):
            batch = random_batch(seed * 10 + i, SMALL, neg_sq, 0.0)
            state, _ = update(state, batch, k, cfg=SMALL, hp=hp)
        return state

    reference = run(0)
    assert int(reference.actor_opt.count) == 1
    assert leaves_equal(reference, run(0))
    assert not leaves_equal(reference, run(1))


def test_bad_policy_delay():
    state = td3_init(jax.random.key(0), SMALL)
    batch = random_batch(1, SMALL, neg_sq, 0.0)
    with pytest.raises(ValueError):
        td3_update(state, batch, jax.random.key(2), SMALL._replace(policy_delay=0), TD3Hparams())


def saturated_actor(state, u):
    """The actor (and its target) with every tanh input at u, whatever the state."""

    def sat(net):
        last = net[-1]
        return (*net[:-1], Dense(w=jnp.zeros_like(last.w), b=jnp.full_like(last.b, u)))

    return state._replace(actor=sat(state.actor), actor_target=sat(state.actor_target))


def test_saturation_penalty_frees_an_actor_stuck_at_a_bound():
    """The terminal bandit r = -(a - 0.3)^2 from an actor whose tanh input is -12 everywhere
    (a = -1; in float32 tanh' is exactly 0 there): plain TD3 never moves it (the trap that
    left the greedy approach at K_x = 0), with preact_cost it reaches 0.3. Catches the
    penalty's sign flipped (u pushed further out), the penalty put on the action a = tanh(u)
    (never beyond the bound: no effect) and a plain L2 on u without the bound (it would bias
    the optimum toward 0, outside 0.05 of 0.3 at this weight)."""
    k_init, k_updates = jax.random.split(jax.random.key(0))
    n = 2000
    batches = random_batch(0, PROBE, lambda a: -((a - 0.3) ** 2).sum(-1), 1.0, (n, 128))
    stuck = saturated_actor(td3_init(k_init, PROBE), -12.0)
    obs = np.random.default_rng(7).uniform(-1, 1, size=(N_EVAL, OBS_DIM)).astype(np.float32)
    keys = jax.random.split(k_updates, n)
    cases = ((0.0, lambda a: np.all(a == -1.0)), (3.0, lambda a: abs(a.mean() - 0.3) < 0.05))
    for cost, ok in cases:
        hp = TD3Hparams(actor_lr=1e-3, critic_lr=3e-3, gamma=0.9, tau=0.05, preact_cost=cost)
        state, _ = _train(stuck, batches, keys, cfg=PROBE, hp=hp)
        a = np.asarray(act(state.actor, obs))
        assert ok(a), (cost, a.mean(), a.min(), a.max())
