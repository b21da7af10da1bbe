"""What every benchmark writes next to its table: a JSON file that names the date, the
device, the jax and Python versions, and then the benchmark's own fields."""

from __future__ import annotations

import json
import platform
from datetime import date
from pathlib import Path

import jax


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
