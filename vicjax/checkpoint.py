"""Atomic checkpoints of any pytree of arrays (a whole TrainState), keyed by tree path.

Owns the file format (FORMAT = 2): one uncompressed `.npz` holding
  - `format`: an int32 scalar, the format version;
  - `meta`: the caller's JSON-serialisable dict, as UTF-8 bytes;
  - `tree/<name>` for every leaf, where <name> is the leaf's path in the tree with its parts
    joined by dots: NamedTuple fields and dataclass attributes by their name, sequence items
    by their index, dict keys by `str(key)`. E.g. `td3.actor.0.w` (TrainState.td3 -> TD3State
    .actor -> the first Dense layer -> w) or `env.data.qpos` (the environments' joint
    positions). A tree that is a single array has the empty name.

Leaves are matched by name, not by position, so a mismatch names the field, a reordering of
fields still loads, and part of a tree (a policy's parameters) can be loaded alone with
`load(path, template, prefix="td3.actor")` without building the rest of the state.

A checkpoint is written to a temporary file in the same folder, fsynced and renamed over the
final name, so a run killed mid-write never leaves a half-written checkpoint.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

FORMAT = 2  # 1 was the unnamed `leaf_00000`... layout in flatten order
_FORMAT_ENTRY = "format"
_META_ENTRY = "meta"
_TREE = "tree/"  # leaf entries are _TREE + name; no leaf name can collide with format or meta
_READ_ERRORS = (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError)


class CheckpointError(ValueError):
    """The checkpoint file is missing, unreadable or does not match the run."""


def key_name(key_path: Sequence[Any]) -> str:
    """The checkpoint name of one leaf from its `tree_flatten_with_path` key path."""
    parts = []
    for k in key_path:
        if isinstance(k, jax.tree_util.GetAttrKey):
            parts.append(k.name)
        elif isinstance(k, jax.tree_util.SequenceKey):
            parts.append(str(k.idx))
        elif isinstance(k, jax.tree_util.DictKey):
            parts.append(str(k.key))
        elif isinstance(k, jax.tree_util.FlattenedIndexKey):
            parts.append(str(k.key))
        else:  # a custom key type: its own string, without jax's brackets and dots
            parts.append(str(k).strip(".[]'\""))
    return ".".join(parts)


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix and name else prefix or name


def _show(name: str) -> str:
    return name or "<root>"


def named_leaves(tree: Any, prefix: str = "") -> tuple[list[tuple[str, Any]], Any]:
    """([(name, leaf), ...] in flatten order, treedef); names are prefixed by `prefix`.

    Raises CheckpointError if two leaves get the same name (dict keys holding dots, or a dict
    with both 1 and "1" as keys), since the file could not tell them apart."""
    with_path, treedef = jax.tree_util.tree_flatten_with_path(tree)
    named = [(_join(prefix, key_name(kp)), x) for kp, x in with_path]
    seen: dict[str, int] = {}
    for i, (name, _) in enumerate(named):
        if name in seen:
            a, b = with_path[seen[name]][0], with_path[i][0]
            raise CheckpointError(
                f"two leaves of the tree share the checkpoint name {_show(name)!r}: "
                f"{jax.tree_util.keystr(a)} and {jax.tree_util.keystr(b)}"
            )
        seen[name] = i
    return named, treedef


def _describe(shape, dtype) -> str:
    return f"{np.dtype(dtype)}{list(shape)}"


def save(path: str | Path, tree: Any, meta: dict) -> None:
    """Writes `tree` (a pytree of arrays) and `meta` to `path`, atomically."""
    path = Path(path)
    named, _ = named_leaves(tree)
    meta_bytes = json.dumps(meta).encode()
    leaves = jax.device_get([x for _, x in named])
    arrays = {}
    for (name, _), x in zip(named, leaves, strict=True):
        a = np.asarray(x)
        if a.dtype.hasobject:
            raise CheckpointError(f"cannot checkpoint {_show(name)}: it is not an array of numbers")
        arrays[_TREE + name] = a
    arrays[_FORMAT_ENTRY] = np.asarray(FORMAT, dtype=np.int32)
    arrays[_META_ENTRY] = np.frombuffer(meta_bytes, dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    """Makes the rename itself durable (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _read_meta(z, path: Path) -> dict:
    meta = json.loads(bytes(z[_META_ENTRY]).decode())
    if not isinstance(meta, dict):
        raise CheckpointError(f"corrupt checkpoint {path}: its meta entry is not a JSON object")
    return meta


def read_meta(path: str | Path) -> dict:
    """The `meta` dict saved with the checkpoint, without reading its arrays."""
    path = Path(path)
    try:
        with np.load(path) as z:
            return _read_meta(z, path)
    except CheckpointError:
        raise
    except _READ_ERRORS as err:
        raise CheckpointError(f"corrupt or unreadable checkpoint {path}: {err}") from None


def _check_format(z, path: Path) -> None:
    if _FORMAT_ENTRY not in z.files:
        if any(k.startswith("leaf_") for k in z.files):
            raise CheckpointError(
                f"checkpoint {path} is in the old unnamed format (leaves by position); "
                f"this vicjax reads format {FORMAT} (leaves by tree path)"
            )
        raise CheckpointError(f"corrupt checkpoint {path}: no {_FORMAT_ENTRY} entry")
    version = z[_FORMAT_ENTRY]
    if version.shape != () or version.dtype.kind not in "iu" or int(version) != FORMAT:
        raise CheckpointError(
            f"checkpoint {path} has format {version.tolist()}, this vicjax reads format {FORMAT}"
        )


def load(path: str | Path, template: Any, prefix: str = "") -> tuple[Any, dict]:
    """(tree, meta): the arrays saved under the names of `template`'s leaves.

    template is a pytree of arrays or ShapeDtypeStructs (e.g. from `jax.eval_shape`); the
    returned tree has its structure and NumPy leaves. With `prefix` (e.g. "td3.actor"),
    template is the subtree saved under that path and only the entries under it are read and
    checked, so a policy loads without the rest of the state. Any entry missing, extra (under
    the prefix), or of another shape or dtype raises CheckpointError naming the field.
    """
    path = Path(path)
    prefix = prefix.strip(".")
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    named, treedef = named_leaves(template, prefix)
    try:
        with np.load(path) as z:
            meta = _read_meta(z, path)
            _check_format(z, path)
            problems = _missing_or_extra(z, path, [name for name, _ in named], prefix)
            leaves = []
            if not problems:
                for name, want in named:
                    a = z[_TREE + name]
                    shape, dtype = tuple(np.shape(want)), _dtype(want)
                    if a.shape != shape or a.dtype != dtype:
                        problems.append(
                            f"checkpoint {path}: {_show(name)} is {_describe(a.shape, a.dtype)}, "
                            f"the run needs {_describe(shape, dtype)}"
                        )
                    leaves.append(a)
    except CheckpointError:
        raise
    except _READ_ERRORS as err:
        raise CheckpointError(f"corrupt or unreadable checkpoint {path}: {err}") from None
    if problems:
        n = len(problems) - 1
        more = f" (and {n} more mismatched {'entry' if n == 1 else 'entries'})" if n else ""
        raise CheckpointError(problems[0] + more)
    return jax.tree.unflatten(treedef, leaves), meta


def _missing_or_extra(z, path: Path, wanted: list[str], prefix: str) -> list[str]:
    """One sentence per entry the run needs and the file lacks, then per entry (under the
    prefix) that the file has and the run does not."""
    stored = {k[len(_TREE) :] for k in z.files if k.startswith(_TREE)}
    if prefix:
        stored = {k for k in stored if k == prefix or k.startswith(prefix + ".")}
        if not stored:
            raise CheckpointError(f"checkpoint {path} has no entries under {prefix}")
    problems = [f"checkpoint {path} has no entry {_show(n)}" for n in wanted if n not in stored]
    problems += [
        f"checkpoint {path} has an entry {_show(n)} that the run does not have"
        for n in sorted(stored - set(wanted))
    ]
    return problems


def _dtype(leaf: Any) -> np.dtype:
    dtype = getattr(leaf, "dtype", None)
    return np.dtype(dtype) if dtype is not None else np.asarray(leaf).dtype
