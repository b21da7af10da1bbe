"""The Brax adapter through Brax's own wrappers (`brax.envs.training.wrap`), as its trainers run
it: time limit and truncation owned by EpisodeWrapper, a fresh cube mass every episode under
AutoResetWrapper, and what Brax's SAC and PPO losses then do at a time limit; then Brax's PPO.

CI cost: every distinct jitted MJX program compiles for a long time on CPU, so the tests share
one tiny wrapped env and ONE jitted program (reset + a scanned PPO/SAC-style unroll); the two
runs of it they read (plain, and with terminations forced) are cached per module. The PPO test
compiles Brax's own programs (its reset, eval reset and training epoch).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax import envs as brax_envs
from brax.envs.wrappers import training as brax_training
from brax.training import acting
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo
from brax.training.agents.sac import losses as sac_losses
from brax.training.agents.sac import networks as sac_networks

import vicjax.brax_env  # registers the environments
from vicjax import env as vic_env

# one worker compiles this module's programs once (pytest-xdist --dist loadgroup)
pytestmark = pytest.mark.xdist_group("brax")

# Tiny: 2 physics steps per control step. vicjax's own episode_steps (1) is SHORTER than the
# Brax time limit (2): an adapter that still applied its own limit would end episodes at step 1.
# C MuJoCo: Brax's trainers on a CPU machine, as a user without a GPU runs them
TINY = dict(control_dt=0.004, episode_steps=1, engine="mujoco")
EPISODE = 2  # Brax's episode_length (EpisodeWrapper)
N = 2  # environment slots
T = 7  # steps per unroll: episodes {1,2}, {3,4}, {5,6}, {7} of each slot
GAMMA = 0.9


@functools.cache
def _env() -> vicjax.brax_env.VicjaxEnv:
    return brax_envs.get_environment("vicjax_lift", **TINY)


@functools.cache
def _wrapped():
    return brax_training.wrap(_env(), episode_length=EPISODE, action_repeat=1)


def _zero_policy(obs, key):
    return jnp.zeros((*obs.shape[:-1], 3)), {}


@functools.cache
def _unroll_fn():
    """jit(reset, optionally force terminations, then T steps of acting.actor_step: the very
    function Brax's SAC calls and PPO's generate_unroll scans)."""
    env = _wrapped()

    def run(key, terminate):
        state = env.reset(jax.random.split(key, N))
        ps = state.pipeline_state
        slot = jnp.arange(N)
        # slot 0: goal at the TCP (success at step 1); slot 1: NaN velocities (diverges)
        at_tcp = (terminate & (slot == 0))[:, None]
        goal = jnp.where(at_tcp, vic_env.UR5Env.obs_position(state.obs), ps.goal)
        nan = (terminate & (slot == 1))[:, None]
        data = ps.data._replace(qvel=jnp.where(nan, jnp.nan, ps.data.qvel))
        start = state.replace(pipeline_state=ps._replace(goal=goal, data=data))

        def body(s, k):
            ns, tr = acting.actor_step(
                env, s, _zero_policy, k, extra_fields=("truncation", "steps", "first_obs")
            )
            rec = {
                "done": ns.done,
                "mass": ns.metrics["mass"],
                "state_mass": ns.pipeline_state.mass,
                "success": ns.metrics["success"],
                "diverged": ns.metrics["diverged"],
                "t": ns.pipeline_state.t,
            }
            return ns, (tr, rec)

        _, (trs, recs) = jax.lax.scan(body, start, jax.random.split(key, T))
        return state.obs, trs, recs

    return jax.jit(run)


@functools.cache
def _unroll(terminate: bool):
    """(reset obs (N, 6), transitions [T, N, ...], records [T, N]) as numpy."""
    return jax.device_get(_unroll_fn()(jax.random.PRNGKey(0), jnp.asarray(terminate)))


TIME_LIMIT_STEPS = np.array([1, 3, 5])  # 0-based step indices where Brax's limit falls


def test_registered_config_and_no_own_time_limit_knob():
    """Registration and kwargs (EnvConfig fields + params); `episode_steps` is exposed for
    Brax's episode_length. Catches: `num_envs` silently accepted; an invalid mass range."""
    env = _env()
    assert isinstance(env, vicjax.brax_env.VicjaxEnv) and env.config.phase == "lift"
    assert env.observation_size == 6 and env.action_size == 3 and env.backend == "mujoco"
    assert env.episode_steps == 1 and env.config.substeps == 2
    approach = brax_envs.get_environment("vicjax_approach", obs="rich")
    assert approach.config.phase == "approach" and approach.observation_size == 13
    p = vic_env.EnvParams(mass_low=2.0, mass_high=3.0)
    assert brax_envs.get_environment("vicjax_lift", params=p).params.mass_high == 3.0
    with pytest.raises(ValueError, match="mass_range"):
        vicjax.brax_env.VicjaxEnv(params=vic_env.EnvParams(mass_low=3.0, mass_high=2.0))
    with pytest.raises(TypeError, match="num_envs"):
        brax_envs.get_environment("vicjax_lift", num_envs=4)
    # brax.envs.create wraps it too (built, not compiled: the tests below run `wrap`)
    created = brax_envs.create("vicjax_lift", episode_length=EPISODE, **TINY)
    assert isinstance(created.unwrapped, vicjax.brax_env.VicjaxEnv)


def test_time_limit_is_truncation_and_termination_is_not():
    """Through `wrap`: the time-limit step has done 1 and truncation 1; a success and a
    divergence have done 1 and truncation 0; no other step is done.
    Catches the old adapter: it ended episodes at vicjax's own limit (episode_steps=1 here,
    before Brax's 2) with done 1, and EpisodeWrapper then overwrote truncation with 0, so the
    time limit read as terminal; and `done` must not include anything but termination."""
    _, tr, rec = _unroll(False)
    done = rec["done"]
    trunc = tr.extras["state_extras"]["truncation"]
    limit = np.zeros((T, N))
    limit[TIME_LIMIT_STEPS] = 1.0
    np.testing.assert_array_equal(done, limit)
    np.testing.assert_array_equal(trunc, limit)
    np.testing.assert_array_equal(tr.discount, 1.0 - limit)
    assert not rec["success"].any() and not rec["diverged"].any()

    _, tr, rec = _unroll(True)
    trunc = tr.extras["state_extras"]["truncation"]
    # step 1: slot 0 succeeded, slot 1 diverged: terminal, not truncated
    assert rec["success"][0, 0] == 1.0 and rec["diverged"][0, 1] == 1.0
    np.testing.assert_array_equal(rec["done"][0], [1.0, 1.0])
    np.testing.assert_array_equal(trunc[0], [0.0, 0.0])
    assert tr.reward[0, 0] > 1000.0  # the success bonus
    # both restart; Brax's limit then falls at steps 3, 5, 7 (indices 2, 4, 6)
    later = np.zeros((T, N))
    later[[2, 4, 6]] = 1.0
    np.testing.assert_array_equal(rec["done"][1:], later[1:])
    np.testing.assert_array_equal(trunc[1:], later[1:])
    # no NaN reaches the agent: the diverged step's next observation is the reset one
    assert np.all(np.isfinite(tr.next_observation)) and np.all(np.isfinite(tr.reward))
    np.testing.assert_array_equal(tr.next_observation[0], tr.extras["state_extras"]["first_obs"][0])


def _flat(tr):
    return jax.tree.map(lambda x: x.reshape((-1, *x.shape[2:])), tr)


def test_brax_sac_critic_masks_time_limit_and_targets_reward_at_termination():
    """Brax's SAC critic loss (brax/training/agents/sac/losses.py:93-101) on transitions
    collected through `wrap` with acting.actor_step (as SAC's own collection does):
        target = r * reward_scaling + discount * gamma * V(next_obs),  discount = 1 - done
        q_error *= 1 - truncation
    So SAC does NOT bootstrap the time-limit transition itself (its next_obs is already the
    auto-reset observation, so it cannot): it masks it out of the critic loss (truncation 1:
    loss exactly 0, whatever its reward). It is never treated as terminal; a terminal one
    (success / divergence: discount 0, truncation 0) is trained to the reward alone, and every
    other transition (discount 1) bootstraps from its next observation.
    Catches the old adapter's time limit read as terminal (truncation 0, discount 0: Q pulled
    to r at the limit), or a truncation not propagated to SAC's `truncation` extra."""
    both = jax.tree.map(lambda a, b: np.concatenate([a, b]), _unroll(False)[1], _unroll(True)[1])
    tr = _flat(both)
    trunc = tr.extras["state_extras"]["truncation"]
    net = sac_networks.make_sac_networks(6, 3, hidden_layer_sizes=(8,))
    q_params = net.q_network.init(jax.random.PRNGKey(1))
    pi_params = net.policy_network.init(jax.random.PRNGKey(2))
    norm = running_statistics.init_state(specs.Array((6,), jnp.dtype("float32")))
    _, critic_loss, _ = sac_losses.make_losses(net, 1.0, GAMMA, 3)
    alpha = jnp.asarray(0.2)

    @jax.jit
    def per_transition(tr):
        def one(t):
            t = jax.tree.map(lambda x: x[None], t)
            return critic_loss(q_params, pi_params, norm, q_params, alpha, t, jax.random.PRNGKey(3))

        return jax.vmap(one)(tr)

    loss = np.asarray(per_transition(tr))
    is_trunc, is_term = trunc == 1.0, (tr.discount == 0.0) & (trunc == 0.0)
    assert is_trunc.sum() == 3 * N + 3 * N and is_term.sum() == 2  # 6 + 6 limits, 2 terminals
    np.testing.assert_array_equal(tr.discount[is_trunc], 0.0)  # done at the limit
    # time limit: masked out, even with a very different reward
    np.testing.assert_array_equal(loss[is_trunc], 0.0)
    bumped = per_transition(tr._replace(reward=tr.reward + 1e3))
    np.testing.assert_array_equal(np.asarray(bumped)[is_trunc], 0.0)
    # terminal: target = reward alone, independent of the next observation
    q = net.q_network.apply(norm, q_params, tr.observation, tr.action)  # (B, 2)
    want = 0.5 * np.mean(np.square(np.asarray(q) - tr.reward[:, None]), axis=-1)
    np.testing.assert_allclose(loss[is_term], want[is_term], rtol=1e-5)
    moved = np.asarray(per_transition(tr._replace(next_observation=tr.next_observation + 1.0)))
    np.testing.assert_allclose(moved[is_term], loss[is_term], rtol=1e-6)
    # ordinary steps bootstrap from the next observation
    ordinary = tr.discount == 1.0
    assert ordinary.sum() > 0 and np.all(moved[ordinary] != loss[ordinary])


def test_brax_ppo_gae_bootstraps_through_time_limit():
    """Brax's PPO (brax/training/agents/ppo/losses.py:213-214 and compute_gae, :68-99) on the
    unroll through `wrap`: termination = (1 - discount) * (1 - truncation), so the time limit
    is no termination; the truncated step itself is masked (delta and advantage 0, value
    target = its own value) and the step before it bootstraps from V of the last observation
    before the limit: vs_0 = r_0 + gamma V(s_1). At a real termination vs_0 = r_0.
    Catches a time limit reported as termination (old adapter) or truncation lost."""
    for terminate in (False, True):
        _, tr, _ = _unroll(terminate)
        trunc = tr.extras["state_extras"]["truncation"]
        termination = (1 - tr.discount) * (1 - trunc)
        values = tr.observation.sum(-1) + 1.0  # any value function of the observation
        boot = tr.next_observation[-1].sum(-1) + 1.0
        vs, adv = ppo_losses.compute_gae(
            truncation=jnp.asarray(trunc),
            termination=jnp.asarray(termination),
            rewards=jnp.asarray(tr.reward),
            values=jnp.asarray(values),
            bootstrap_value=jnp.asarray(boot),
            lambda_=0.95,
            discount=GAMMA,
        )
        vs, adv = np.asarray(vs), np.asarray(adv)
        limits = trunc == 1.0
        np.testing.assert_array_equal(termination[limits], 0.0)
        np.testing.assert_array_equal(adv[limits], 0.0)
        np.testing.assert_allclose(vs[limits], values[limits], rtol=1e-6)
        # step 1 (index 0): bootstrapped unless it terminated
        want = tr.reward[0] + GAMMA * values[1] * (1.0 - termination[0])
        np.testing.assert_allclose(vs[0], want, rtol=1e-5)
        np.testing.assert_array_equal(termination[0], [1.0, 1.0] if terminate else [0.0, 0.0])


def test_fresh_mass_every_episode_under_auto_reset():
    """Through `wrap`, one slot runs 4 episodes: each has its own mass (constant within it, in
    [mass_low, mass_high], the one the physics ran with), and the observation the agent acts
    on at every episode start is AutoResetWrapper's first_obs (the reset observation).
    Catches the old adapter's AutoReset mass freeze (first_pipeline_state restored the whole
    vicjax state, mass included: each slot kept its first mass for the whole run)."""
    reset_obs, tr, rec = _unroll(False)
    mass = rec["mass"]  # (T, N)
    live = rec["done"] == 0.0  # (where done, AutoResetWrapper has put the reset state back)
    np.testing.assert_array_equal(mass[live], rec["state_mass"][live])
    starts = np.array([0, 2, 4, 6])
    for k in range(N):
        per_episode = mass[starts, k]
        assert len(set(per_episode.tolist())) == len(starts), per_episode  # all differ
        np.testing.assert_array_equal(mass[starts[:-1] + 1, k], per_episode[:-1])
        assert np.all((per_episode >= 1.0) & (per_episode <= 4.0))
    assert len(set(mass[0].tolist())) == N  # slots differ too
    # every episode starts where its reset left it, seen through first_obs
    first_obs = tr.extras["state_extras"]["first_obs"]
    np.testing.assert_array_equal(rec["t"][starts], 1)
    for i in starts:
        np.testing.assert_array_equal(tr.observation[i], first_obs[i])
        np.testing.assert_array_equal(tr.observation[i], reset_obs)


class _MassLog(brax_envs.Wrapper):
    """Outermost wrapper recording, from inside Brax's compiled unroll, each step's masses."""

    def __init__(self, env, log):
        super().__init__(env)
        self._log = log

    def step(self, state, action):
        nstate = self.env.step(state, action)
        jax.debug.callback(
            lambda m: self._log.append(np.array(m).reshape(-1)), nstate.metrics["mass"]
        )
        return nstate


def test_brax_ppo_trains_with_fresh_mass_per_episode():
    """Brax PPO's own `ppo.train` (its `wrap`, its rollouts, 2 tiny updates) through the
    adapter: the masses its rollouts saw (logged by an outer wrapper via `wrap_env_fn`) change
    between the two episodes of each slot, each lasting Brax's episode_length steps.
    Catches the AutoReset mass freeze in Brax's real trainer, and an adapter that breaks
    PPO's pmap / replication (the `jax.device_put_replicated` shim)."""
    log = []

    def wrap_fn(env, **kw):
        return _MassLog(brax_training.wrap(env, **kw), log)

    make_policy, params, metrics = ppo.train(
        environment=_env(),
        num_timesteps=8,  # 2 training steps of 2 envs x unroll 2: 4 steps, 2 episodes a slot
        num_envs=N,
        num_eval_envs=N,
        episode_length=EPISODE,
        batch_size=2,
        num_minibatches=1,
        unroll_length=2,
        num_updates_per_batch=1,
        num_evals=0,
        run_evals=False,
        wrap_env_fn=wrap_fn,
        network_factory=functools.partial(
            ppo_networks.make_ppo_networks,
            policy_hidden_layer_sizes=(8,),
            value_hidden_layer_sizes=(8,),
        ),
        seed=0,
    )
    policy = make_policy(params, deterministic=True)
    action, _ = policy(jnp.zeros(6), jax.random.PRNGKey(0))
    assert action.shape == (3,) and np.all(np.isfinite(action))
    assert np.isfinite(float(metrics.get("training/sps", 0.0)))
    masses = np.stack(log)  # (4 steps, N)
    assert masses.shape == (4, N)
    for k in range(N):
        values, counts = np.unique(masses[:, k], return_counts=True)
        assert len(values) == 2 and np.all(counts == EPISODE), masses[:, k]
