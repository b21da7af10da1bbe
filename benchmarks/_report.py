"""What every benchmark shares: `best_time`, the best wall time of a compiled program over a
few calls after a warm one, `random_steps`, an environment stepped with uniformly random
actions (the states the benchmarks time from, and the work they time), `write_json`, the
JSON next to its table that names the date, the device, the jax and Python versions, and then
the benchmark's own fields, and `sweep_rows`, the members of a sweep read with other seeds'
sweeps of the same config."""

from __future__ import annotations

import csv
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


def random_steps(env, steps: int):
    """`run(state, key, params)`: `steps` batched `env.step`s with actions uniform in [-1, 1]
    (a fresh subkey a step), un-jitted, for jax.jit or a larger program."""
    n = env.cfg.num_envs

    def run(s, key, p):
        def body(c, k):
            a = jax.random.uniform(k, (n, env.cfg.act_dim), minval=-1.0, maxval=1.0)
            return env.step(c, a, p), None

        return jax.lax.scan(body, s, jax.random.split(key, steps))[0]

    return run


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


def sweep_rows(folders, key=lambda row: (row["variant"], row["seed"])) -> list[tuple[Path, dict]]:
    """(folder, summary row) of every member of the sweep folders given (the first, and others
    holding other seeds of the same config), in order. A key (by default the variant and the
    seed) in two folders is refused: the same member would count twice."""
    rows, seen = [], {}
    for folder in map(Path, folders):
        with open(folder / "summary.csv", newline="") as f:
            summary = list(csv.DictReader(f))
        if not summary:
            raise ValueError(f"{folder / 'summary.csv'}: no members")
        for row in summary:
            k = key(row)
            if k in seen:
                raise ValueError(f"{k} is in more than one folder: {seen[k]} and {folder}")
            seen[k] = folder
            rows.append((folder, row))
    return rows
