#!/usr/bin/env bash
# One GPU session's measurements, in order of priority, each under its own time limit:
# the environment throughput table, then the lift training run. Writes everything to $OUT.
# Usage (on the GPU machine, after installing the MuJoCo wheels):
#   bash benchmarks/gpu_session.sh BENCH_SECONDS TRAIN_SECONDS
set -u
out=${OUT:-results/gpu}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$out/gpu.txt"
date -u | tee -a "$out/gpu.txt"
timeout "${1:-300}" python3 benchmarks/env_throughput.py --envs 1024 4096 16384 \
    --interface torque admittance --out "$out/env_throughput.json" 2>&1 | grep -v warp \
    | tee "$out/bench.log"
timeout "${2:-240}" python3 -m vicjax.train --config experiments/lift_vic.toml --out /tmp/lift \
    2>&1 | grep -v warp | tee "$out/train.log" | tail -30
cp /tmp/lift/metrics.csv /tmp/lift/eval.json /tmp/lift/config.toml "$out/" 2>/dev/null
ls /tmp/lift
