"""Checkpoints keyed by tree path: bitwise round trips, errors that name the field, loading a
subtree alone, and the atomic write. Small stand-in trees, no MJX: NamedTuples, tuples of
Dense layers (as vicjax.nn builds them) and a registered dataclass shaped like mjx.Data."""

import dataclasses
import os
import re
import zipfile
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import checkpoint as ckpt


class Dense(NamedTuple):
    w: jax.Array
    b: jax.Array


class Adam(NamedTuple):
    count: jax.Array
    mu: tuple
    nu: tuple


class TD3(NamedTuple):
    actor: tuple  # of Dense
    actor_target: tuple  # a sibling whose name starts with "actor": a prefix trap
    critic1: tuple
    actor_opt: Adam
    step: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Data:
    """Like mjx.Data: a dataclass pytree with attributes and a nested private dataclass."""

    qpos: jax.Array
    qvel: jax.Array
    _impl: "Impl"


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Impl:
    efc_J: jax.Array
    contact_geom: jax.Array


class Env(NamedTuple):
    data: Data
    mass: jax.Array


class State(NamedTuple):
    env: Env
    td3: TD3
    key: jax.Array
    iteration: jax.Array


META = {"chunk": 3, "iteration": 40, "wall_s": 1.5, "seed": 0}


def _mlp(rng, sizes):
    return tuple(
        Dense(
            jnp.asarray(rng.normal(size=(i, o)), jnp.float32),
            jnp.asarray(rng.normal(size=o), jnp.float32),
        )
        for i, o in zip(sizes[:-1], sizes[1:], strict=True)
    )


def make_state(obs_dim=13, hidden=32, seed=0):
    rng = np.random.default_rng(seed)
    actor = _mlp(rng, (obs_dim, hidden, 3))
    zeros = jax.tree.map(jnp.zeros_like, actor)
    data = Data(
        qpos=jnp.asarray(rng.normal(size=(4, 15)), jnp.float32),
        qvel=jnp.asarray(rng.normal(size=(4, 14)), jnp.float32),
        _impl=Impl(
            efc_J=jnp.asarray(rng.normal(size=(4, 5, 14)), jnp.float32),
            contact_geom=jnp.asarray(rng.integers(0, 20, size=(4, 5, 2)), jnp.int32),
        ),
    )
    td3 = TD3(
        actor=actor,
        actor_target=_mlp(rng, (obs_dim, hidden, 3)),
        critic1=_mlp(rng, (obs_dim + 3, hidden, 1)),
        actor_opt=Adam(jnp.asarray(7, jnp.int32), zeros, zeros),
        step=jnp.asarray(21, jnp.int32),
    )
    return State(
        env=Env(data, jnp.asarray(rng.uniform(1, 4, size=4), jnp.float32)),
        td3=td3,
        key=jax.random.PRNGKey(3),
        iteration=jnp.asarray(40, jnp.int32),
    )


def _template(tree):
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), tree)


def _assert_bitwise(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()


@pytest.fixture
def saved(tmp_path):
    ts = make_state()
    path = tmp_path / "checkpoints" / "last.npz"
    ckpt.save(path, ts, META)
    return path, ts


def test_round_trip_is_bitwise_and_keeps_meta(saved):
    """Catches a save or load that changes a value, a dtype (int32 counters or PRNG keys read
    back as floats) or the tree structure, or that drops or alters meta."""
    path, ts = saved
    back, meta = ckpt.load(path, _template(ts))
    _assert_bitwise(back, ts)
    assert meta == META
    assert ckpt.read_meta(path) == META
    # concrete arrays work as a template too
    _assert_bitwise(ckpt.load(path, ts)[0], ts)


def test_entries_are_named_by_tree_path(saved):
    """Catches entries named by position (leaf_00000...), names that differ between
    NamedTuples, tuple indices and dataclass attributes, and a missing format version."""
    path, _ = saved
    with np.load(path) as z:
        files = set(z.files)
        assert int(z["format"]) == ckpt.FORMAT
    for name in (
        "td3.actor.0.w",
        "td3.actor.1.b",
        "td3.actor_opt.mu.0.w",
        "td3.critic1.1.b",
        "env.data.qpos",
        "env.data._impl.efc_J",
        "iteration",
    ):
        assert "tree/" + name in files
    assert not any(f.startswith("leaf_") for f in files)
    names = [n for n, _ in ckpt.named_leaves(make_state())[0]]
    assert len(names) == len(set(names)) == len(jax.tree.leaves(make_state()))


def test_wrong_shape_names_the_field(saved):
    """Catches a shape check that is missing, or whose message gives only a leaf index: a
    checkpoint of a 32-input actor loaded by a run with 13 inputs must say which array."""
    path, _ = saved
    other = _template(make_state(obs_dim=32))
    with pytest.raises(ckpt.CheckpointError) as err:
        ckpt.load(path, other)
    msg = str(err.value)
    assert str(path) in msg
    assert "td3.actor.0.w is float32[13, 32], the run needs float32[32, 32]" in msg
    assert "more mismatched entries" in msg  # actor_target and critic1 differ too


def test_wrong_dtype_names_the_field(saved):
    """Catches a load that checks shapes but not dtypes, so an int32 counter saved as int32
    would silently come back into a float slot (or the reverse)."""
    path, ts = saved
    tpl = _template(ts)
    tpl = tpl._replace(td3=tpl.td3._replace(step=jax.ShapeDtypeStruct((), jnp.float32)))
    with pytest.raises(
        ckpt.CheckpointError, match=r"td3\.step is int32\[\], the run needs float32"
    ):
        ckpt.load(path, tpl)


def test_missing_and_extra_entries_name_the_field(saved, tmp_path):
    """Catches a load that zips names with the template by position or ignores leftovers: a
    run with one more critic layer must name the entry the file lacks, and a file with an
    entry the run has no place for must name that entry."""
    path, ts = saved
    bigger = ts._replace(td3=ts.td3._replace(critic1=_mlp(np.random.default_rng(1), (16, 8, 8, 1))))
    with pytest.raises(
        ckpt.CheckpointError,
        match=r"has no entry td3\.critic1\.2\.w \(and 1 more mismatched entry\)",
    ):
        ckpt.load(path, _template(bigger))

    small = tmp_path / "small.npz"
    ckpt.save(small, bigger, META)
    with pytest.raises(ckpt.CheckpointError) as err:
        ckpt.load(small, _template(ts))
    assert "has an entry td3.critic1.2.b that the run does not have" in str(err.value)


def test_partial_load_of_a_subtree(saved):
    """Catches a partial load that needs the whole state's template, that reads siblings
    whose names merely start with the prefix (actor_target under "td3.actor"), or that
    checks nothing: the actor alone loads bitwise, a wrong actor template is refused by name."""
    path, ts = saved
    actor, meta = ckpt.load(path, _template(ts.td3.actor), prefix="td3.actor")
    _assert_bitwise(actor, ts.td3.actor)
    assert meta == META
    layer, _ = ckpt.load(path, _template(ts.td3.actor[1]), prefix="td3.actor.1")
    _assert_bitwise(layer, ts.td3.actor[1])
    qpos, _ = ckpt.load(path, _template(ts.env.data.qpos), prefix="env.data.qpos")
    _assert_bitwise(qpos, ts.env.data.qpos)

    with pytest.raises(ckpt.CheckpointError, match=r"td3\.actor\.0\.w is float32\[13, 32\]"):
        ckpt.load(path, _template(make_state(obs_dim=7).td3.actor), prefix="td3.actor")
    with pytest.raises(ckpt.CheckpointError, match=r"has an entry td3\.actor\.1\.b that"):
        ckpt.load(path, _template(ts.td3.actor[:1]), prefix="td3.actor")
    with pytest.raises(ckpt.CheckpointError, match=r"has no entries under td3\.actr"):
        ckpt.load(path, _template(ts.td3.actor), prefix="td3.actr")


def test_reordered_fields_load_by_name(tmp_path):
    """Catches a load that matches leaves by flatten order: a NamedTuple whose fields were
    reordered (and a dataclass with reordered attributes) still gets each value by name,
    where a positional load would swap same-shaped arrays without any error."""

    class Before(NamedTuple):
        a: jax.Array
        b: jax.Array
        data: Data

    class After(NamedTuple):
        data: Data
        b: jax.Array
        a: jax.Array

    @jax.tree_util.register_dataclass
    @dataclasses.dataclass(frozen=True)
    class Data2:
        _impl: Impl
        qvel: jax.Array
        qpos: jax.Array

    s = make_state().env.data
    before = Before(jnp.arange(3.0), jnp.arange(3.0) + 10, s)
    path = tmp_path / "c.npz"
    ckpt.save(path, before, {})
    tpl = After(Data2(s._impl, s.qvel, s.qpos), before.b, before.a)
    after, _ = ckpt.load(path, _template(tpl))
    np.testing.assert_array_equal(after.a, before.a)
    np.testing.assert_array_equal(after.b, before.b)
    np.testing.assert_array_equal(after.data.qpos, s.qpos)
    np.testing.assert_array_equal(after.data.qvel, s.qvel)
    np.testing.assert_array_equal(after.data._impl.efc_J, s._impl.efc_J)


def test_corrupt_unreadable_and_old_files_name_the_file(saved, tmp_path):
    """Catches a truncated, garbage, missing or old-format (unnamed leaves) file escaping as
    a raw zipfile/KeyError/ValueError instead of a CheckpointError naming the file."""
    path, ts = saved
    tpl = _template(ts)
    data = path.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a checkpoint at all" * 10)
    for bad in (trunc, junk):
        with pytest.raises(ckpt.CheckpointError, match=re.escape(f"unreadable checkpoint {bad}")):
            ckpt.read_meta(bad)
        with pytest.raises(ckpt.CheckpointError, match=re.escape(str(bad))):
            ckpt.load(bad, tpl)
    with pytest.raises(ckpt.CheckpointError, match="checkpoint not found"):
        ckpt.load(tmp_path / "nope.npz", tpl)
    with pytest.raises(ckpt.CheckpointError, match=re.escape(str(tmp_path / "nope.npz"))):
        ckpt.read_meta(tmp_path / "nope.npz")

    old = tmp_path / "old.npz"
    leaves = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(ts))}
    np.savez(old, meta=np.frombuffer(b'{"chunk": 1}', np.uint8), **leaves)
    assert ckpt.read_meta(old) == {"chunk": 1}
    with pytest.raises(ckpt.CheckpointError, match="old unnamed format"):
        ckpt.load(old, tpl)
    assert zipfile.is_zipfile(path)  # the good file was left alone


def test_atomic_write_leaves_no_tmp_and_keeps_the_old_file(saved, monkeypatch):
    """Catches a write that is not to a temporary file renamed into place (a crash mid-write
    would destroy the previous checkpoint) or that leaves `*.tmp` files behind, after a
    successful save or a failed one."""
    path, ts = saved
    ckpt.save(path, ts, {**META, "chunk": 4})  # overwrite in place
    assert ckpt.read_meta(path)["chunk"] == 4
    assert not list(path.parent.glob("*.tmp"))

    def crash(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="disk full"):
        ckpt.save(path, make_state(seed=5), {**META, "chunk": 5})
    monkeypatch.undo()
    assert not list(path.parent.glob("*.tmp"))
    back, meta = ckpt.load(path, _template(ts))
    assert meta["chunk"] == 4
    _assert_bitwise(back, ts)


def test_colliding_names_are_refused(tmp_path):
    """Catches two leaves silently sharing one entry (the second overwriting the first): dict
    keys with dots can spell another leaf's path, and the save must refuse the tree."""
    tree = {"a.b": jnp.zeros(2), "a": {"b": jnp.ones(2)}}
    with pytest.raises(ckpt.CheckpointError, match="share the checkpoint name 'a.b'"):
        ckpt.save(tmp_path / "c.npz", tree, {})
    assert not list(tmp_path.iterdir())
