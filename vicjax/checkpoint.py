"""Atomic checkpoints of any pytree of arrays (a whole TrainState), and their validation.

Owns the file format: one `.npz` with the flattened leaves in tree order (`leaf_00000`, ...)
and a JSON `meta` entry. A checkpoint is written to a temporary file in the same folder and
renamed over the final name, so a run killed mid-write never leaves a half-written checkpoint.
Loading checks every leaf's shape and dtype against a template of the expected state.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import jax
import numpy as np


class CheckpointError(ValueError):
    """The checkpoint file is missing, unreadable or does not match the run."""


def save(path: str | Path, tree: Any, meta: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    leaves = jax.device_get(jax.tree.leaves(tree))
    arrays = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_meta(path: str | Path) -> dict:
    path = Path(path)
    try:
        with np.load(path) as z:
            return json.loads(bytes(z["meta"]).decode())
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise CheckpointError(f"corrupt or unreadable checkpoint {path}: {err}") from None


def load(path: str | Path, template: Any) -> tuple[Any, dict]:
    """(tree, meta); template is a pytree of arrays or ShapeDtypeStructs of the same structure."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    want, treedef = jax.tree.flatten(template)
    try:
        with np.load(path) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            names = sorted(k for k in z.files if k.startswith("leaf_"))
            if len(names) != len(want):
                raise CheckpointError(
                    f"checkpoint {path} holds {len(names)} arrays, the run needs {len(want)}"
                )
            leaves = []
            for name, w in zip(names, want, strict=True):
                a = z[name]
                if a.shape != tuple(w.shape) or a.dtype != w.dtype:
                    raise CheckpointError(
                        f"checkpoint {path}: {name} is {a.dtype}{list(a.shape)}, the run needs "
                        f"{w.dtype}{list(w.shape)}"
                    )
                leaves.append(a)
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise CheckpointError(f"corrupt or unreadable checkpoint {path}: {err}") from None
    return jax.tree.unflatten(treedef, leaves), meta
