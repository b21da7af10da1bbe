"""What every benchmark shares: `best_time`, the best wall time of a compiled program over a
few calls after a warm one, and `write_json`, the JSON next to its table that names the date,
the device, the jax and Python versions, and then the benchmark's own fields."""

from __future__ import annotations

import json
import platform
import time
from datetime import date
from pathlib import Path

import jax


def best_time(fn, *args, repeats: int = 3) -> float:
    """Seconds of the fastest of `repeats` calls of fn(*args), after one warm call."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def write_json(path: str | Path, **fields) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = {
        "date": date.today().isoformat(),
        "device": jax.devices()[0].device_kind,
        "jax": jax.__version__,
        "python": platform.python_version(),
    }
    path.write_text(json.dumps({**head, **fields}, indent=2) + "\n")
    print(f"wrote {path}")
    return path
