"""Run by test_distributed.py as one process of a job (or alone with four devices): a sweep of
four members and a training run of eight environments, each spread over every process's
devices (two CPU devices a process here, gloo between the processes), on the fake environment
(tests/fakes.py: the trainer's state, members, batches and collectives are what is spread).
Process 0 writes the sweep's summary and members (`sweep.write_outputs`) and the run's last
chunk statistics, greedy evaluation and final parameters to OUT; the test compares them with
those of one process holding all four devices.

    python _multiprocess_check.py SMOKE_SWEEP OUT PROCESS_ID NUM_PROCESSES PORT [ENV]
    (NUM_PROCESSES 1: no coordinator, four devices in this one process)

ENV is `fake` (default: the sweep and the run above), `mjx` (the sweep alone, on the real MJX
environment: minutes of compilation on a CPU) or `late` (the fake sweep prepared, then process
1 comes 4 s late to a gather that process 0 waits 1 s for, issue 36).
"""

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

import jax
import numpy as np

smoke, out, pid, count, port = sys.argv[1:6]
kind = sys.argv[6] if len(sys.argv) > 6 else "fake"
pid, count = int(pid), int(count)
jax.config.update("jax_num_cpu_devices", 4 // count)

from fakes import FakeEnv  # noqa: E402

from vicjax import config as vcfg  # noqa: E402
from vicjax import distributed, parallel, programs, rollouts, runner, sweep  # noqa: E402
from vicjax.trainer import make_trainer  # noqa: E402

args = argparse.Namespace(coordinator=None, num_processes=None, process_id=None, cluster=None)
if count > 1:
    args = argparse.Namespace(
        coordinator=f"localhost:{port}", num_processes=count, process_id=pid, cluster=None
    )
procs = distributed.initialize(args)
assert jax.device_count() == 4 and jax.local_device_count() == 4 // count
MJX = 'env.engine="mjx"'  # the fake environment stands in; the C engine takes one device a process

# ---- a sweep: four members over the four devices, each process training its own two --------
cfg = vcfg.load(smoke, ["train.devices=0", "sweep.seeds=[0, 1]", MJX, "train.iterations=20"])
members = sweep.expand(cfg)
fake = FakeEnv(cfg.spec().env) if kind in ("fake", "late") else None
(g,) = [sweep.prepare(m, env=fake) for m in sweep.group(members)]
assert g.padding == 0 and len(g.members) == 4
if kind == "late":
    import time

    # a process that comes late to a gather: process 0 waits 1 s for process 1, which comes
    # after 4 (gloo alone would wait 30 s and gather; `host` meets at `sync` first)
    distributed.sync("prepared")
    if procs.writer:
        distributed._JOB["procs"] = dataclasses.replace(procs, sync_timeout_s=1.0)
    else:
        time.sleep(4.0)
    x = jax.make_array_from_callback((4,), g.progs.sharding, lambda idx: np.arange(4.0)[idx])
    try:
        late = {"gathered": distributed.host(x).tolist()}
    except distributed.SyncTimeout as err:
        late = {"sync_timeout": str(err)}
    print(json.dumps({"ok": True, "process": procs.index, **late}))
    sys.stdout.flush()
    os._exit(0)  # the job's runtime saw a failed meeting: its shutdown barrier would wait
rows, _, actors = sweep.run_group(g, log=lambda *a: None)
actors = distributed.host(actors)
if kind == "mjx":
    if procs.writer:
        sweep.write_outputs(Path(out), members, rows, sweep.swept_keys(cfg), wall=0.0)
        np.savez(Path(out) / "actors.npz", *jax.tree.leaves(actors))
    print(json.dumps({"ok": True, "process": procs.index, "of": procs.count}), flush=True)
    sys.exit(0)

# ---- one run: eight environments over the four devices, the learner replicated ------------
run_cfg = vcfg.load(smoke, ["train.devices=0", MJX])
spec = run_cfg.spec()
mesh = programs.device_mesh(spec, 0)
split = parallel.leading(mesh)
progs = programs.Programs(
    make_trainer(spec, env=FakeEnv(spec.env), batch_sharding=split), sharding=split
)
ts = progs.place(progs.init(runner.run_keys(0)[0], run_cfg.hyper()))
for c in rollouts.chunks(progs, ts, run_cfg.hyper(), 0, 2):
    ts = c.state
run_stats = runner.summarise(c.stats)
evaluation = runner.summarise(rollouts.evaluate(progs, ts.td3.actor, run_cfg.hyper(), ts.key, 16))
run_stats.update({f"eval_{k}": v for k, v in evaluation.items()})
critic = distributed.host(ts.td3.critic1)

if procs.writer:
    out = Path(out)
    sweep.write_outputs(out, members, rows, sweep.swept_keys(cfg), wall=0.0)
    np.savez(out / "actors.npz", *jax.tree.leaves(actors))
    np.savez(out / "critic.npz", *jax.tree.leaves(critic))
    (out / "run.json").write_text(json.dumps(run_stats))
print(json.dumps({"ok": True, "process": procs.index, "of": procs.count}), flush=True)
