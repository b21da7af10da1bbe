"""Run by test_parallel.py in a subprocess with four host devices: a sharded sweep and a
sharded training run against their one-device counterparts. Prints one JSON line."""

import json
import sys

import jax
import numpy as np

from vicjax import config as vcfg
from vicjax import sweep
from vicjax.train import make_programs

SMOKE, SMOKE_SWEEP = sys.argv[1], sys.argv[2]
TINY = ["train.iterations=4", "train.chunk=4"]
assert len(jax.devices()) == 4, jax.devices()


LR = vcfg.load(SMOKE).td3.lr


def close(a, b):
    """Equal up to float32 reassociation (a split batch, an all-reduce) as Adam passes it on:
    where a gradient is ~0 the noise can flip its sign and move a weight by up to ~lr in one
    update, so two Adam steps' worth (see test_sweep's member test)."""
    jax.tree.map(lambda x, y: np.testing.assert_allclose(x, y, rtol=2e-3, atol=2 * LR), a, b)


def n_devices(x):
    return len(x.sharding.device_set)


# ---- a sweep of 3 members over 4 devices: padded to 4, members split over the devices -------
def sweep_actor(devices):
    over = [*TINY, f"train.devices={devices}", "sweep.seeds=[0, 1, 2]", "sweep.grid={}"]
    g = sweep.prepare(sweep.expand(vcfg.load(SMOKE_SWEEP, over)))
    ts = g.progs.init(g.keys, g.hyper)
    ts, _ = g.progs.chunk(ts, g.hyper, True)
    return g, ts


g1, one = sweep_actor(1)
g4, four = sweep_actor(4)
assert g1.padding == 0 and g4.padding == 1
leaf = jax.tree.leaves(four.td3.actor)[0]
assert n_devices(leaf) == 4 and leaf.shape[0] == 4
close(jax.tree.map(lambda x: x[:3], four.td3.actor), one.td3.actor)
assert not np.allclose(leaf[0], leaf[1])  # different seeds stay different


# ---- one run, its 8 environments over 4 devices, learner replicated ---------------------------
def train_state(devices):
    # smoke.toml as it is: the one-device program is then the one test_train compiles, which
    # the session's persistent XLA cache may already hold
    cfg = vcfg.load(SMOKE, [f"train.devices={devices}"])
    progs = make_programs(cfg)
    hyper = progs.trainer.hyper()
    ts = progs.place(progs.init(jax.random.PRNGKey(3), hyper))
    ts, stats = progs.chunk(ts, hyper, True)
    return ts, stats


t1, s1 = train_state(1)
t4, s4 = train_state(4)
assert float(s4.updates) > 0 and float(s4.updates) == float(s1.updates)
assert n_devices(t4.env.data.qpos) == 4
w = jax.tree.leaves(t4.td3.actor)[0]
assert w.sharding.is_fully_replicated and n_devices(w) == 4
close(t4.td3.actor, t1.td3.actor)
close(t4.td3.critic1, t1.td3.critic1)
# the actions come from actors equal up to the all-reduce's float32 reassociation, and contact
# amplifies that: the states agree to well under a millimetre (and a milliradian)
np.testing.assert_allclose(t4.env.data.qpos, t1.env.data.qpos, rtol=0, atol=1e-3)
print(json.dumps({"ok": True, "updates": float(s4.updates)}))
