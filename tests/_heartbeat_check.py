"""Run by test_distributed.py as one process of a two-process job (gloo between CPU
processes): joined through `vicjax.distributed.initialize`, as the command-line jobs join, it
gathers a small array spread over both processes' devices in a loop (what a sweep does after
every chunk: `distributed.host`), printing each round, until it is stopped. The test kills
the other process and times how long this one waits.

    python _heartbeat_check.py PORT PROCESS_ID
"""

import argparse
import sys
import time

import jax
import numpy as np

from vicjax import distributed, parallel

port, pid = sys.argv[1:3]
args = argparse.Namespace(
    coordinator=f"localhost:{port}", num_processes=2, process_id=int(pid), cluster=None
)
distributed.initialize(args)
split = parallel.leading(parallel.mesh(jax.devices(), "members"))
for i in range(1_000_000):
    values = np.arange(2.0) + i
    x = jax.make_array_from_callback(values.shape, split, lambda idx, v=values: v[idx])
    print(f"round {i}: {distributed.host(x).tolist()}", flush=True)
    time.sleep(0.05)
