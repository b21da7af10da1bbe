"""`python -m vicjax.train --config PATH [--set section.key=value ...] [--out DIR] [--resume]
[--coordinator HOST:PORT --num-processes N --process-id I | --cluster auto]`

The thin command line around `vicjax.training`: it validates the config before anything
compiles, writes the resolved `config.toml`, says when it compiles and how long that took,
runs the chunks with a progress line (env steps/s, success rate, time left), appends one
`metrics.csv` row and one TensorBoard record per chunk, writes atomic checkpoints that hold
everything needed to continue, resumes from the last one with `--resume`, and ends with a
greedy evaluation in `eval.json` and the run's learning curves in `curves.png` (redrawn from
the whole `metrics.csv` after a resume). Bad input (config, overrides, checkpoint) exits with
status 2 and one line naming it.

Over several processes (`vicjax.distributed`: one per host, or per device of the C MuJoCo
engine) every process runs the same program on its share of the environments (`train.devices`
counts every process's devices) and process 0 alone writes the run folder, which the others
read from the same path to `--resume` (a filesystem all hosts share).
"""

from __future__ import annotations

import argparse
import sys

from vicjax import checkpoint as ckpt
from vicjax import config as vcfg
from vicjax import distributed, training


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m vicjax.train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, help="TOML file with [env], [td3], [train]")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a config value, in TOML syntax (repeatable)",
    )
    ap.add_argument("--out", default=None, help="run folder (default: runs/<config name>)")
    ap.add_argument("--resume", action="store_true", help="continue from DIR's last checkpoint")
    distributed.add_arguments(ap)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        procs = distributed.initialize(args)
        cfg, out, resume = training.prepare(
            args.config, args.set, args.out, args.resume, procs.writer
        )
        training.train(cfg, out, resume, procs=procs)
    except (
        vcfg.ConfigError,
        ckpt.CheckpointError,
        training.UsageError,
        distributed.UsageError,
    ) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
