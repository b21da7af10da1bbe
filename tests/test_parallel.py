"""Several devices: a sharded sweep and a sharded training run equal the unsharded ones (four
CPU host devices in a subprocess, since the device count is fixed when jax starts)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vicjax import config as vcfg
from vicjax import parallel, programs

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.toml"
SMOKE_SWEEP = ROOT / "experiments" / "smoke_sweep.toml"


def test_sharded_sweep_and_training_equal_unsharded():
    """A sweep's members and a run's environments spread over four devices equal the run on
    one device: catches shardings that change the arithmetic (gradients not averaged over
    the devices' shares, a member axis split wrongly, padding members leaking in)."""
    flags = os.environ.get("XLA_FLAGS", "")  # the suite's optimisation level (conftest.py)
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=4")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "tests"), env.get("PYTHONPATH", "")])
    p = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tests" / "_sharded_check.py"),
            str(SMOKE_SWEEP),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=1200,
    )
    assert p.returncode == 0, p.stderr[-4000:]
    assert json.loads(p.stdout.strip().splitlines()[-1])["ok"]


def test_device_requests_refused_naming_the_field():
    cfg = vcfg.load(SMOKE)
    with pytest.raises(vcfg.ConfigError, match="train.devices = 64"):
        programs.device_mesh(cfg.spec(), 64)
    with pytest.raises(vcfg.ConfigError, match=r"train\.devices must lie in"):
        vcfg.load(SMOKE, ["train.devices=-1"])
    assert programs.device_mesh(cfg.spec(), 1) is None
    assert parallel.padded(6, 4) == 8 and parallel.padded(8, 4) == 8


def test_flags_added_after_vicjax_s_own_still_count():
    """Importing vicjax adds its XLA option to XLA_FLAGS; a flag that a child process (or the
    user) adds after it must still take effect. Catches a word in vicjax's flags that XLA does
    not read as a flag (it stops parsing there and silently drops what follows: the bare
    `intra_op_parallelism_threads=1` that once followed `--xla_cpu_multi_thread_eigen`)."""
    import vicjax  # noqa: F401  (sets its option in this process's XLA_FLAGS)

    flags = os.environ["XLA_FLAGS"]
    assert "--xla_cpu_multi_thread_eigen=false" in flags
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=3")
    code = "import vicjax, jax; print(jax.device_count())"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=ROOT, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip().splitlines()[-1] == "3", (flags, p.stdout)
