"""The trainers of benchmarks/peers.py, each as its own users run it, behind one contract:

    train(setting, seed, clock) -> Trained(act, snapshots, env_steps, info)

`clock` (peers.Clock) is started before the trainer builds anything (environment, networks,
programs: compilation counts against the budget); the trainer calls `clock.snap(env_steps,
params)` whenever its own loop lets it look (vicjax and rejax between jitted chunks, SB3 and
SBX at every vector step, Brax at the end of each of its epochs) and stops at the first look
past the budget. `act(params, obs) -> action` is the trained policy's deterministic action as
a pure JAX function of its parameters (SB3's PyTorch actor rewritten as the same MLP), so
`vicjax.rollouts.policy_rounds` judges every trainer's snapshots on the same episodes.

Settings per trainer: "defaults", the library's documented defaults (one environment where
that is its default, its own networks and discount), and "suited", one setting suited to this
task: vicjax's network sizes and discount (0.95), its exploration noise where the method has
one, and a number of parallel environments that suits the library. Never tuned down.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vicjax import config as vcfg
from vicjax import programs, rollouts, runner
from vicjax.td3 import td3_act

GAMMA = 0.95  # vicjax's discount for the precision lift (its kept config)
HIDDEN = (256, 256)  # vicjax's actor and critic widths for the precision lift


@dataclasses.dataclass
class Trained:
    act: Callable  # act(params, obs) -> action in [-1, 1]
    env_steps: int
    info: dict


class Stop(Exception):
    """Raised from a library's callback to end its training at the budget."""


# ---- vicjax ----------------------------------------------------------------------------------
VICJAX = {
    # experiments/precision_lift/torque_vic.toml: the task's documented config (4096 envs)
    "defaults": "experiments/precision_lift/torque_vic.toml",
    # the study's kept config (results/precision_lift/try_error_obs): 1024 envs
    "suited": "results/precision_lift/try_error_obs/config.toml",
    # on a GPU (MJX): the task's config, written for one GPU
    "gpu": "experiments/precision_lift/torque_vic.toml",
    # not a setting of its own but the test of why SB3 TD3 learns faster on the CPU: the kept
    # config run with SB3 TD3's suited loop (32 worlds, 8 updates of 256 after each step of
    # them, 10,000 steps of warm-up, explore noise 0.2, buffer 10^6): SB3's update-to-data
    # ratio (1 update of 256 per 4 env steps; the kept config's is 16 of 1024 per 1024)
    "sb3_loop": "results/precision_lift/try_error_obs/config.toml",
}
VICJAX_SET = {
    "sb3_loop": ["env.num_envs=32", "td3.batch_size=256", "td3.updates_per_iteration=8",
                 "td3.warmup_steps=10000", "td3.buffer_size=1000000", "train.chunk=100"],
}  # fmt: skip


def vicjax_td3(setting: str, seed: int, clock, engine: str = "mujoco") -> Trained:
    sets = [*VICJAX_SET.get(setting, []), f"train.seed={seed}", f'env.engine="{engine}"']
    cfg = vcfg.load(VICJAX[setting], sets)
    spec, hyper = cfg.spec(), cfg.hyper()
    k_init, _ = runner.run_keys(seed)
    progs = programs.for_run(spec).compile(k_init, hyper)
    ts = progs.init(k_init, hyper)
    last = 0.0
    for c in rollouts.chunks(progs, ts, hyper, 0, 1 << 30):
        ts = c.state
        steps = int(c.state.iteration) * spec.num_envs
        if not clock.snap(steps, ts.td3.actor):
            break
        last = c.seconds
    return Trained(
        act=td3_act, env_steps=clock.env_steps,
        info={"config": VICJAX[setting], "set": sets, "num_envs": spec.num_envs, "chunk_s": last,
              "compile_s": progs.compile_s},
    )  # fmt: skip


# ---- Stable-Baselines3 and SBX (the SB3 API) --------------------------------------------------
SB3_SUITED_ENVS = 32


def _sb3_env(setting: str, engine: str):
    """defaults: one Gymnasium env (SB3 wraps it in a DummyVecEnv of one); suited: the native
    vector env through vicjax.sb3_env (one call steps every world)."""
    import gymnasium

    import vicjax.gym as vgym
    from vicjax.sb3_env import VecEnv

    if setting == "defaults":
        return gymnasium.make("vicjax/PrecisionLift-v0", engine=engine)
    return VecEnv(vgym.VectorEnv(SB3_SUITED_ENVS, "PrecisionLift-v0", engine=engine))


def _sb3_learn(model, clock, params_of) -> int:
    from stable_baselines3.common.callbacks import BaseCallback

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            return clock.snap(self.model.num_timesteps, lambda: params_of(self.model))

    model.learn(total_timesteps=1 << 40, callback=Budget())
    return int(model.num_timesteps)


def _torch_mlp_params(seq) -> list:
    """The (W, b) of every Linear of a torch Sequential, as NumPy, in order."""
    import torch

    return [
        (m.weight.detach().cpu().numpy().T.copy(), m.bias.detach().cpu().numpy().copy())
        for m in seq
        if isinstance(m, torch.nn.Linear)
    ]


def relu_tanh_mlp(params, obs):
    """SB3's TD3 actor (Linear-ReLU ... Linear-Tanh) in JAX."""
    x = obs
    for i, (w, b) in enumerate(params):
        x = x @ w + b
        x = jnp.tanh(x) if i == len(params) - 1 else jax.nn.relu(x)
    return x


def sb3_td3(setting: str, seed: int, clock, engine: str = "mujoco") -> Trained:
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    torch.manual_seed(seed)
    env = _sb3_env(setting, engine)
    if setting == "defaults":
        kw: dict[str, Any] = {}
    else:
        kw = dict(
            learning_rate=3e-4, buffer_size=1_000_000, learning_starts=10_000, batch_size=256,
            gamma=GAMMA, train_freq=1, gradient_steps=8, policy_delay=2,
            target_policy_noise=0.2, target_noise_clip=0.5,
            action_noise=NormalActionNoise(np.zeros(3), 0.2 * np.ones(3)),
            policy_kwargs=dict(net_arch=list(HIDDEN)),
        )  # fmt: skip
    model = TD3("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kw)
    steps = _sb3_learn(model, clock, lambda m: _torch_mlp_params(m.actor.mu))
    return Trained(act=relu_tanh_mlp, env_steps=steps, info={"kwargs": _jsonable(kw)})


def sbx_crossq(setting: str, seed: int, clock, engine: str = "mujoco") -> Trained:
    from sbx import CrossQ

    env = _sb3_env(setting, engine)
    if setting == "defaults":
        kw: dict[str, Any] = {}
    else:
        from stable_baselines3.common.noise import NormalActionNoise

        del NormalActionNoise  # CrossQ explores by its entropy term, as SAC does
        kw = dict(
            learning_rate=1e-3, buffer_size=1_000_000, learning_starts=10_000, batch_size=256,
            gamma=GAMMA, train_freq=1, gradient_steps=8,
        )  # fmt: skip
    model = CrossQ("MlpPolicy", env, seed=seed, verbose=0, **kw)
    actor = model.policy.actor

    def params_of(m):
        s = m.policy.actor_state
        return {"params": s.params, "batch_stats": s.batch_stats}

    def act(params, obs):
        # flax's own apply: SBX replaced the module's with a jit that traces `train`
        from flax import linen

        return linen.Module.apply(actor, params, obs, train=False).mode()

    steps = _sb3_learn(model, clock, params_of)
    return Trained(act=act, env_steps=steps, info={"kwargs": _jsonable(kw)})


# ---- rejax -----------------------------------------------------------------------------------
def rejax_td3(setting: str, seed: int, clock, engine: str = "mujoco") -> Trained:
    from rejax import TD3

    import vicjax.gym as vgym
    from vicjax.gymnax_env import GymnaxEnv

    cfg = vgym.settings("PrecisionLift-v0", 1, {"engine": engine})
    genv = GymnaxEnv.create(cfg.spec().env, cfg.hyper().env)
    if setting == "defaults":
        kw: dict[str, Any] = {}
        piece_envs = 1
    else:
        kw = dict(
            num_envs=256, num_epochs=4, batch_size=1024, buffer_size=300_000,
            fill_buffer=20_480, learning_rate=3e-4, gamma=GAMMA, exploration_noise=0.2,
            target_noise=0.2, target_noise_clip=0.5, policy_delay=2,
        )  # fmt: skip
        if setting == "gpu":  # vicjax's GPU config's batch: 4096 worlds, 32 updates of 2048
            kw.update(num_envs=4096, num_epochs=32, batch_size=2048, buffer_size=1_000_000,
                      fill_buffer=40_960)  # fmt: skip
        # (its networks stay 64 x 64: rejax 0.1.3's TD3.create_agent writes
        # hidden_layer_sizes=(64, 64) beside **actor_kwargs, so passing widths raises
        # "multiple values for keyword argument 'hidden_layer_sizes'")
        piece_envs = kw["num_envs"]
    algo = TD3.create(env=genv, env_params=genv.default_params, **kw)
    # the host looks between jitted pieces of 20 iterations of every world (512 steps at least)
    piece = max(512, piece_envs * algo.policy_delay * 20)
    algo = algo.replace(
        total_timesteps=piece, eval_freq=piece, skip_initial_evaluation=True,
        eval_callback=lambda algo, ts, rng: jnp.zeros(()),
    )  # fmt: skip
    init = jax.jit(algo.init_state)
    train = jax.jit(lambda ts: algo.train(train_state=ts)[0])
    ts = init(jax.random.PRNGKey(seed))
    while True:
        ts = train(ts)
        if not clock.snap(int(ts.global_step), ts.actor_ts.params):
            break
    actor = algo.actor

    def act(params, obs):
        return actor.apply(params, obs)

    return Trained(
        act=act, env_steps=clock.env_steps, info={"kwargs": _jsonable(kw), "piece_env_steps": piece}
    )


# ---- Brax (SAC and PPO, through vicjax.brax_env) ----------------------------------------------
def _brax_env(engine: str):
    from brax import envs as brax_envs

    import vicjax.brax_env  # noqa: F401  (registers vicjax_lift)
    import vicjax.gym as vgym

    cfg = vgym.settings("PrecisionLift-v0", 1, {"engine": engine})
    fields = dataclasses.asdict(cfg.spec().env)
    fields = {k: v for k, v in fields.items() if k not in ("phase", "num_envs")}
    env = brax_envs.get_environment("vicjax_lift", params=cfg.hyper().env, **fields)
    return env


def _brax_run(train_fn, clock, kwargs, ppo: bool) -> tuple[Callable, int]:
    """Runs a Brax trainer with its evaluator replaced by one that keeps the parameters it is
    handed at the end of every epoch (Brax's own evaluation is not run: every trainer is
    judged afterwards, outside the budget); the look at the clock is Brax's own callback after
    it (SAC: progress_fn, PPO: policy_params_fn), which ends training at the budget. The
    deterministic policy is Brax's own, `make_policy(params, deterministic=True)`."""
    from brax.training import acting

    made: dict = {}

    class Capture:
        def __init__(self, eval_env, eval_policy_fn, **_):
            made["make_policy"] = eval_policy_fn.func  # functools.partial(make_policy, ...)

        def run_evaluation(self, policy_params, training_metrics, aggregate_episodes=True):
            made["params"] = policy_params
            return {}

    def progress(step, metrics):
        if not clock.snap(step, made["params"]):
            raise Stop

    def params_fn(step, make_policy, params):
        if not clock.snap(step, params):
            raise Stop

    original = acting.Evaluator
    acting.Evaluator = Capture
    hooks = {"policy_params_fn": params_fn} if ppo else {"progress_fn": progress}
    try:
        train_fn(**hooks, **kwargs)
    except Stop:
        pass
    finally:
        acting.Evaluator = original
    make_policy = made["make_policy"]

    def act(params, obs):
        return make_policy(params, deterministic=True)(obs, jax.random.PRNGKey(0))[0]

    return act, clock.env_steps


def brax_sac(setting: str, seed: int, clock, engine: str = "mujoco") -> Trained:
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    env = _brax_env(engine)
    if setting == "defaults":
        # (num_timesteps and num_evals only set the budget's reach and how often the clock is
        # read: an epoch of about 25 s here)
        kw: dict[str, Any] = dict(num_timesteps=1_000_000, num_evals=1000)
    else:
        kw = dict(
            num_timesteps=8_000_000, num_evals=400, num_envs=256, batch_size=1024,
            learning_rate=3e-4, discounting=GAMMA, grad_updates_per_step=4,
            min_replay_size=20_480, max_replay_size=300_000, normalize_observations=True,
            network_factory=functools.partial(
                sac_networks.make_sac_networks, hidden_layer_sizes=HIDDEN
            ),
        )  # fmt: skip
        if setting == "gpu":  # vicjax's GPU config's batch: 4096 worlds, 32 updates of 2048
            # (num_timesteps / num_evals is the env steps between two looks at the clock: 100k,
            # a few seconds on a card; 1M made a look every ~100 s and a curve of one point)
            kw.update(num_timesteps=40_000_000, num_envs=4096, batch_size=2048,
                      grad_updates_per_step=32, min_replay_size=40_960,
                      max_replay_size=1_000_000)  # fmt: skip
    fn = functools.partial(sac.train, environment=env, episode_length=env.episode_steps,
                           seed=seed)  # fmt: skip
    act, steps = _brax_run(fn, clock, kw, ppo=False)
    return Trained(act=act, env_steps=steps, info={"kwargs": _jsonable(kw)})


def brax_ppo(setting: str, seed: int, clock, engine: str = "mujoco") -> Trained:
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    env = _brax_env(engine)
    if setting == "defaults":
        kw: dict[str, Any] = dict(num_timesteps=2_000_000, num_evals=400)
    else:
        kw = dict(
            num_timesteps=15_000_000, num_evals=400, num_envs=256, unroll_length=10,
            batch_size=256, num_minibatches=8, num_updates_per_batch=4, learning_rate=3e-4,
            entropy_cost=1e-3, discounting=GAMMA, normalize_observations=True,
            network_factory=functools.partial(
                ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=HIDDEN,
                value_hidden_layer_sizes=HIDDEN,
            ),
        )  # fmt: skip
        if setting == "gpu":  # 4096 worlds, Brax's usual MJX batch shape
            # (200k env steps between looks at the clock; 2M let the 2026-12-22 run train 318 s
            # of a 150-s budget before its first look after compiling)
            kw.update(num_timesteps=80_000_000, num_envs=4096, batch_size=1024,
                      num_minibatches=32)  # fmt: skip
    fn = functools.partial(ppo.train, environment=env, episode_length=env.episode_steps,
                           seed=seed)  # fmt: skip
    act, steps = _brax_run(fn, clock, kw, ppo=True)
    return Trained(act=act, env_steps=steps, info={"kwargs": _jsonable(kw)})


TRAINERS = {
    "vicjax_td3": vicjax_td3,
    "sb3_td3": sb3_td3,
    "sbx_crossq": sbx_crossq,
    "rejax_td3": rejax_td3,
    "brax_sac": brax_sac,
    "brax_ppo": brax_ppo,
}
LIBRARY = {
    "vicjax_td3": "vicjax",
    "sb3_td3": "stable_baselines3",
    "sbx_crossq": "sbx",
    "rejax_td3": "rejax",
    "brax_sac": "brax",
    "brax_ppo": "brax",
}


def _jsonable(kw: dict) -> dict:
    out = {}
    for k, v in kw.items():
        if isinstance(v, dict):
            out[k] = _jsonable(v)
        elif isinstance(v, int | float | str | bool | list | tuple) or v is None:
            out[k] = list(v) if isinstance(v, tuple) else v
        elif isinstance(v, functools.partial):
            out[k] = f"{v.func.__module__}.{v.func.__name__}({_jsonable(v.keywords)})"
        else:
            out[k] = repr(v)
    return out
