"""benchmarks/greedy_diagnostics.py's measurements (issue 14: why a greedy policy does worse
than the exploring one), on the fake environment's trainer: no MuJoCo program is compiled."""

import _bench
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fakes import MassFakeEnv

from vicjax import env as E
from vicjax import programs
from vicjax.td3 import TD3Config, TD3Hparams
from vicjax.trainer import Hyper, TrainSpec, make_trainer


@pytest.fixture(scope="module")
def trained():
    cfg = E.EnvConfig(num_envs=8, episode_steps=4)
    spec = TrainSpec(
        env=cfg,
        td3=TD3Config(obs_dim=6, act_dim=3, actor_hidden=(8,), critic_hidden=(8,), policy_delay=2),
        batch_size=8,
        updates_per_iteration=1,
        buffer_size=256,
        warmup_steps=8,
        chunk=8,
    )
    progs = programs.Programs(make_trainer(spec, env=MassFakeEnv(cfg)))
    hyper = Hyper(td3=TD3Hparams(explore_noise=0.5), env=E.EnvParams())
    ts = progs.init(jax.random.PRNGKey(0), hyper)
    ts, _ = progs.chunk(ts, hyper)
    return progs, hyper, jax.device_get(ts)


def test_greedy_and_exploring_on_the_same_episodes(trained):
    """Catches the exploring evaluation being the greedy one (no noise: equal returns), the
    paired difference computed on other episodes (it must equal the rates' difference), and
    evaluation rounds joined along the wrong axis."""
    progs, hyper, ts = trained
    res = _bench.load("greedy_diagnostics").policy_outcomes(
        progs, ts.td3.actor, hyper, jax.random.PRNGKey(3), 16
    )
    g, e = res["policies"]["greedy"], res["policies"]["exploring"]
    assert g["reward"] != e["reward"]
    # 16 episodes are two rounds of 8: per-axis distances stay 3 (rounds joined on episodes)
    assert len(g["final_distance_axes_m"]) == 3
    d = res["greedy_minus_exploring_success"]["mean"]
    assert d == pytest.approx(g["success"] - e["success"])


def test_action_profile_reads_the_actor_and_the_critic(trained):
    """The greedy actions are the actor's on the replay's states (histograms sum to one) and
    the Q profile along each axis is the critic's: planting a critic whose Q peaks at
    a_z = +1 must show the critic preferring +1 on z. Catches the profile taken along the
    wrong axis or from the wrong network."""
    progs, hyper, ts = trained
    diag = _bench.load("greedy_diagnostics")
    res = diag.action_profile(ts, 32, jax.random.PRNGKey(1))
    assert res["states"] == 32
    for ax in res["axes"]:
        assert sum(ax["greedy_hist"]) == pytest.approx(1.0)
        assert len(ax["q_profile_mean"]) == diag.LEVELS
        assert np.all(np.isfinite(ax["q_profile_mean"]))
    # a critic that reads only a_z, linearly: Q = 5 a_z (the input's last entry)
    # (ReLU hidden unit 0 = relu(a_z + 1) >= 0 on [-1, 1], output 5 x unit 0)
    layers = [d._replace(w=jnp.zeros_like(d.w), b=jnp.zeros_like(d.b)) for d in ts.td3.critic1]
    layers[0] = layers[0]._replace(w=layers[0].w.at[-1, 0].set(1.0), b=layers[0].b.at[0].set(1.0))
    layers[-1] = layers[-1]._replace(w=layers[-1].w.at[0, 0].set(5.0))
    planted = ts._replace(td3=ts.td3._replace(critic1=type(ts.td3.critic1)(layers)))
    z = diag.action_profile(planted, 32, jax.random.PRNGKey(1))["axes"][2]
    assert z["critic_best_mean"] == pytest.approx(1.0)
    assert np.all(np.diff(z["q_profile_mean"]) >= 0)


def test_action_profile_measures_the_actors_saturation(trained):
    """An actor whose last layer puts the tanh's input at -12 on x whatever the state (and
    at 0 elsewhere) shows median |u| = 12 and tanh' < 0.01 everywhere on x, none on y and z.
    Catches the saturation read from the actions instead of the tanh's inputs (|a| = 1 gives
    no size) and the measure reported on the wrong axis."""
    _, _, ts = trained
    diag = _bench.load("greedy_diagnostics")
    last = ts.td3.actor[-1]
    last = last._replace(w=jnp.zeros_like(last.w), b=jnp.zeros_like(last.b).at[0].set(-12.0))
    stuck = ts._replace(td3=ts.td3._replace(actor=(*ts.td3.actor[:-1], last)))
    axes = diag.action_profile(stuck, 32, jax.random.PRNGKey(1))["axes"]
    assert axes[0]["preact_abs_median"] == pytest.approx(12.0)
    assert axes[0]["tanh_slope_below_0.01"] == 1.0 and axes[0]["at_low_bound"] == 1.0
    for ax in axes[1:]:
        assert ax["preact_abs_median"] == 0.0 and ax["tanh_slope_below_0.01"] == 0.0


def test_mass_probe_measures_what_a_policy_makes_of_the_mass():
    """benchmarks/mass_probe.py's `probe` on synthetic rollouts whose answers are known: K_z
    = 1000 m + 2000 N/m, observation 2 (scaled z) = the sag m g / K_z, observation 1 noise.
    Catches the slope fitted the wrong way round (kg per N/m), R^2 scored on the fitted half
    (noise would then score above 0)."""
    probe = _bench.load("mass_probe").probe
    rng = np.random.default_rng(0)
    T, B = 4, 512
    mass = rng.uniform(1.0, 4.0, B)
    goal = np.zeros((B, 3))
    goal[:, 2] = 0.3
    kz = np.broadcast_to(1000.0 * mass + 2000.0, (T, B))
    k = np.stack([np.full((T, B), 500.0), np.full((T, B), 500.0), kz], -1)
    lo, hi = np.asarray(E.WORKSPACE_LOW), np.asarray(E.WORKSPACE_HIGH)
    z = goal[:, 2] - mass * 9.81 / kz  # (T, B) the spring's sag
    obs = np.zeros((T, B, 4))
    obs[..., 2] = 2.0 * (z - lo[2]) / (hi[2] - lo[2]) - 1.0
    obs[..., 1] = rng.normal(size=(T, B))  # no mass in it
    res = probe(obs, k, np.ones((T, B), bool), mass, goal)
    s = res["steps"][2]
    assert s["k_z_slope_n_per_m_per_kg"] == pytest.approx(1000.0, rel=1e-6)
    assert s["k_z_mass_corr"] == pytest.approx(1.0, abs=1e-9)
    assert s["r2_sag"] == pytest.approx(1.0, abs=1e-6)  # K_z (z_d - z) / g is the mass
    assert s["r2_linear"] > 0.9
    # 64 columns of noise explain nothing on held-out episodes (on the fitted half they
    # would score about 64 / 256 = 0.25)
    noise = probe(rng.normal(size=(T, B, 64)), k, np.ones((T, B), bool), mass, goal)
    assert noise["steps"][1]["r2_linear"] < 0.05
    assert s["sag_mm_per_kg"] > 0
