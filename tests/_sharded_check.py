"""Run by test_parallel.py in a subprocess with four host devices: a training run whose
environment batch is split over the devices, and a sweep whose members are split over them,
each against the same program on one device. On the fake environment (tests/fakes.py): what
is sharded is the trainer's state, batches and members, and the partitioner splits an MJX
environment's pure array code the same way; the fake keeps it to seconds of compilation.
Prints one JSON line."""

import json
import sys

import jax
import numpy as np
from fakes import FakeEnv

from vicjax import config as vcfg
from vicjax import parallel, programs, runner, sweep
from vicjax.trainer import make_trainer

SMOKE_SWEEP = sys.argv[1]
# the fake environment stands in for the UR5: the engine only has to allow several devices
MJX = 'env.engine="mjx"'
assert len(jax.devices()) == 4, jax.devices()
LR = vcfg.load(SMOKE_SWEEP).td3.lr


def close(a, b):
    """Equal up to float32 reassociation (a split batch, an all-reduce) as Adam passes it on:
    where a gradient is ~0 the noise can flip its sign and move a weight by up to ~lr in one
    update, so two Adam steps' worth (see test_sweep's member test)."""
    jax.tree.map(lambda x, y: np.testing.assert_allclose(x, y, rtol=2e-3, atol=2 * LR), a, b)


def n_devices(x):
    return len(x.sharding.device_set)


def train_state(devices, seed=0):
    """One chunk of the plain training run's programs and keys, on `devices` devices (the
    mesh `programs.for_run` makes for train.devices, with the fake environment)."""
    cfg = vcfg.load(SMOKE_SWEEP, [f"train.devices={devices}", f"train.seed={seed}", MJX])
    spec = cfg.spec()
    m = programs.device_mesh(spec, devices)
    split = None if m is None else parallel.leading(m)
    trainer = make_trainer(spec, env=FakeEnv(spec.env), batch_sharding=split)
    progs = programs.Programs(trainer, sharding=split)
    ts = progs.place(progs.init(runner.run_keys(seed)[0], cfg.hyper()))
    return progs.chunk(ts, cfg.hyper())


one, s1 = train_state(1)

# ---- a sweep of 3 seeds over 4 devices: padded to 4, members split over the devices ---------
over = ["train.devices=4", "sweep.seeds=[0, 1, 2]", "sweep.grid={}", MJX]
spec = vcfg.load(SMOKE_SWEEP).spec()
g = sweep.prepare(sweep.expand(vcfg.load(SMOKE_SWEEP, over)), env=FakeEnv(spec.env))
assert g.padding == 1
ts = g.progs.init(g.keys, g.hyper)
ts, _ = g.progs.chunk(ts, g.hyper)
leaf = jax.tree.leaves(ts.td3.actor)[0]
assert n_devices(leaf) == 4 and leaf.shape[0] == 4
close(runner.member(ts.td3.actor, 0), one.td3.actor)  # member 0 is seed 0
assert not np.allclose(leaf[0], leaf[1], atol=10 * LR)  # different seeds stay different

# ---- the same run, its 8 environments over 4 devices, learner replicated ---------------------
four, s4 = train_state(4)
u1, u4 = float(s1.learner.updates), float(s4.learner.updates)
assert u4 > 0 and u4 == u1
assert n_devices(four.env.obs) == 4
w = jax.tree.leaves(four.td3.actor)[0]
assert w.sharding.is_fully_replicated and n_devices(w) == 4
close(four.td3.actor, one.td3.actor)
close(four.td3.critic1, one.td3.critic1)
np.testing.assert_array_equal(four.env.obs[:, :3], one.env.obs[:, :3])  # same t, episode ids
# ---- the C MuJoCo engine: one device per process (its host models are per process) ----------
for devices in (0, 4):
    try:
        programs.device_mesh(vcfg.load(SMOKE_SWEEP, [f"train.devices={devices}"]).spec(), devices)
    except vcfg.ConfigError as err:
        assert "one device per process" in str(err) and "train.devices" in str(err), err
    else:
        raise AssertionError("the C engine took four devices of one process")
print(json.dumps({"ok": True, "updates": u4}))
