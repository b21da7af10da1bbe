"""Run by test_parallel.py in a subprocess with four host devices: a sharded training run
(the UR5 environments split over the devices) against the same run on one device, whose
result the parent test computed with the suite's own compiled programs and passed as an .npz
file; and a sweep's members split over the devices against the one-device program, on the
fake environment (the member sharding is the learner's, not MuJoCo's; one MJX program fewer
to compile). Prints one JSON line."""

import json
import sys

import jax
import numpy as np
from fakes import FakeEnv

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import runner, sweep
from vicjax.trainer import make_trainer

SMOKE_SWEEP, REFERENCE = sys.argv[1], sys.argv[2]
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
    """One chunk of the plain training run (`python -m vicjax.train`'s programs and keys)."""
    cfg = vcfg.load(SMOKE_SWEEP, [f"train.devices={devices}", f"train.seed={seed}"])
    progs = runner.programs(cfg.spec(), cfg.train.devices)
    hyper = cfg.hyper()
    ts = progs.place(progs.init(runner.run_keys(seed)[0], hyper))
    return progs.chunk(ts, hyper)


cfg1 = vcfg.load(SMOKE_SWEEP)
template = jax.eval_shape(
    runner.programs(cfg1.spec()).chunk,
    jax.eval_shape(runner.programs(cfg1.spec()).init, runner.run_keys(0)[0], cfg1.hyper()),
    cfg1.hyper(),
)
(one, s1), _ = ckpt.load(REFERENCE, template)

# ---- a sweep of 3 seeds over 4 devices: padded to 4, members split over the devices ---------
over = ["train.devices=4", "sweep.seeds=[0, 1, 2]", "sweep.grid={}"]
spec = cfg1.spec()
g = sweep.prepare(sweep.expand(vcfg.load(SMOKE_SWEEP, over)), env=FakeEnv(spec.env))
assert g.padding == 1
ts = g.progs.init(g.keys, g.hyper)
ts, _ = g.progs.chunk(ts, g.hyper)
leaf = jax.tree.leaves(ts.td3.actor)[0]
assert n_devices(leaf) == 4 and leaf.shape[0] == 4
fake_one = runner.Programs(make_trainer(spec, env=FakeEnv(spec.env)))
ref = fake_one.chunk(fake_one.init(runner.run_keys(0)[0], cfg1.hyper()), cfg1.hyper())[0]
close(runner.member(ts.td3.actor, 0), ref.td3.actor)  # member 0 is seed 0
assert not np.allclose(leaf[0], leaf[1], atol=10 * LR)  # different seeds stay different

# ---- the same run, its 8 environments over 4 devices, learner replicated ---------------------
four, s4 = train_state(4)
u1, u4 = float(s1.learner.updates), float(s4.learner.updates)
assert u4 > 0 and u4 == u1
assert n_devices(four.env.data.qpos) == 4
w = jax.tree.leaves(four.td3.actor)[0]
assert w.sharding.is_fully_replicated and n_devices(w) == 4
close(four.td3.actor, one.td3.actor)
close(four.td3.critic1, one.td3.critic1)
# the actions come from actors equal up to the all-reduce's float32 reassociation, and contact
# amplifies that: the states agree to well under a millimetre (and a milliradian)
np.testing.assert_allclose(four.env.data.qpos, one.env.data.qpos, rtol=0, atol=1e-3)
print(json.dumps({"ok": True, "updates": u4}))
