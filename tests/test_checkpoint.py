"""jaxrl.workflow.checkpoint: orbax round trips of a batched carry with typed keys, errors, retention."""

import shutil

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl.workflow.checkpoint import (
    Checkpointer,
    CheckpointError,
    from_storable,
    load_tree,
    save_tree,
    to_storable,
)
from jaxrl.workflow.sweep import batch_sharding


@flax.struct.dataclass
class Carry:
    params: dict
    key: jax.Array  # [B] typed keys
    done: jax.Array  # [B] bool
    count: jax.Array  # [B] int8


def make_carry(seed: int = 0) -> Carry:
    sh = batch_sharding()
    keys = jax.random.split(jax.random.key(seed), 4)
    carry = Carry(
        params={"w": jnp.arange(12.0).reshape(4, 3) + seed, "h": jnp.ones((4, 2), jnp.float16)},
        key=keys,
        done=jnp.array([True, False, True, False]),
        count=jnp.arange(4, dtype=jnp.int8),
    )
    return jax.device_put(carry, sh)


def abstract(carry):
    return jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding), carry
    )


def assert_carry_equal(a: Carry, b: Carry):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    np.testing.assert_array_equal(jax.random.key_data(a.key), jax.random.key_data(b.key))
    # The keys still work as keys: the same draws.
    np.testing.assert_array_equal(
        jax.vmap(jax.random.uniform)(a.key), jax.vmap(jax.random.uniform)(b.key)
    )
    for x, y in zip(jax.tree.leaves(to_storable(a)), jax.tree.leaves(to_storable(b)), strict=True):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_storable_round_trip_without_disk():
    carry = make_carry()
    stored = to_storable(carry)
    assert stored.key.dtype == jnp.uint32 and stored.key.shape == (4, 2)
    assert_carry_equal(from_storable(stored, abstract(carry)), carry)


def test_save_restore_history_meta_and_retention(tmp_path):
    ckpt = Checkpointer(tmp_path / "ck", max_to_keep=2)
    history = {"episode_return": np.array([[1.0, np.nan], [3.0, 4.0]], np.float32)}
    for step in (3, 6, 9):
        ckpt.save(step, make_carry(step), history, {"chunk": 0, "updates_done": step})
    assert ckpt.steps() == [6, 9]  # keeps the last 2
    carry, hist, meta = ckpt.restore(abstract(make_carry()))
    assert meta == {"chunk": 0, "updates_done": 9}
    assert_carry_equal(carry, make_carry(9))
    assert carry.params["w"].sharding == batch_sharding()
    np.testing.assert_array_equal(hist["episode_return"], history["episode_return"])
    carry6, _, _ = ckpt.restore(abstract(make_carry()), step=6)
    assert_carry_equal(carry6, make_carry(6))
    # A save killed mid-way leaves orbax's temporary folder, which is not a checkpoint.
    (tmp_path / "ck" / "12.orbax-checkpoint-tmp-123").mkdir()
    assert Checkpointer(tmp_path / "ck").latest_step() == 9


def test_checkpoint_errors(tmp_path):
    ckpt = Checkpointer(tmp_path / "ck")
    with pytest.raises(CheckpointError, match="No checkpoint in"):
        ckpt.restore(abstract(make_carry()))
    ckpt.save(1, make_carry(), {}, {"chunk": 0})
    with pytest.raises(CheckpointError, match="No checkpoint step 2"):
        ckpt.read_meta(2)
    # A carry of another structure (e.g. another learner version).
    other = abstract(make_carry()).replace(count=jax.ShapeDtypeStruct((4, 5), jnp.int8))
    with pytest.raises(CheckpointError, match="different structure|damaged"):
        ckpt.restore(other)
    # Damaged files.
    (tmp_path / "ck" / "1" / "carry" / "manifest.ocdbt").write_bytes(b"not a manifest")
    with pytest.raises(CheckpointError, match=r"ck/1 is damaged or unreadable"):
        ckpt.restore(abstract(make_carry()))
    shutil.rmtree(tmp_path / "ck" / "1" / "meta")
    with pytest.raises(CheckpointError, match="damaged or unreadable"):
        ckpt.read_meta(1)
    with pytest.raises(ValueError, match="max_to_keep"):
        Checkpointer(tmp_path / "x", max_to_keep=0)


def test_set_aside_a_damaged_step(tmp_path):
    ckpt = Checkpointer(tmp_path / "ck", max_to_keep=3)
    for step in (1, 2):
        ckpt.save(step, make_carry(step), {}, {"chunk": 0})
    moved = ckpt.set_aside(2)
    assert moved.name.startswith("damaged-2-") and moved.is_dir()
    assert ckpt.steps() == [1]
    ckpt.save(2, make_carry(7), {}, {"chunk": 0})  # the step can be written again
    assert ckpt.steps() == [1, 2]
    assert_carry_equal(ckpt.restore(abstract(make_carry()))[0], make_carry(7))
    ckpt.close()


def test_save_tree_and_load_tree(tmp_path):
    carry = make_carry(5)
    save_tree(tmp_path / "final", carry)
    assert_carry_equal(load_tree(tmp_path / "final", abstract(carry)), carry)
    plain = load_tree(tmp_path / "final")  # no target: nested dicts of key data, one device
    np.testing.assert_array_equal(plain["key"], jax.random.key_data(carry.key))
    np.testing.assert_array_equal(plain["params"]["w"], carry.params["w"])
    with pytest.raises(CheckpointError, match="No saved tree"):
        load_tree(tmp_path / "nothing")


def make_carry_with_empty_leaves(seed: int = 0) -> dict:
    """A carry with leaves of zero size (MJX's ``Data.act`` for a model without actuator
    states is ``[B, 0]``), typed keys of zero size among them."""
    sh = batch_sharding()
    carry = {
        "x": jnp.arange(8.0).reshape(4, 2) + seed,
        "act": jnp.zeros((4, 0), jnp.float32),
        "mask": jnp.zeros((4, 3, 0), jnp.bool_),
        "no_keys": jax.random.split(jax.random.key(seed), (4, 0)),
    }
    return jax.device_put(carry, sh)


def assert_tree_equal(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_zero_size_leaves_round_trip(tmp_path):
    """orbax refuses arrays of zero size; checkpoints and saved trees keep them exactly
    (shape, dtype, sharding), with and without a restore target."""
    carry = make_carry_with_empty_leaves(3)
    target = abstract(carry)
    assert_tree_equal(from_storable(to_storable(carry), target), carry)
    ckpt = Checkpointer(tmp_path / "ck", max_to_keep=1)
    ckpt.save(1, carry, {}, {"chunk": 0})
    restored, _, meta = ckpt.restore(target)
    ckpt.close()
    assert meta == {"chunk": 0}
    assert_tree_equal(restored, carry)
    assert restored["act"].sharding == carry["act"].sharding
    save_tree(tmp_path / "final", carry)
    assert_tree_equal(load_tree(tmp_path / "final", target), carry)
    plain = load_tree(tmp_path / "final")  # no target: empty NumPy arrays of the same shape
    assert plain["act"].shape == (4, 0) and plain["act"].dtype == np.float32
    assert plain["mask"].shape == (4, 3, 0) and plain["mask"].dtype == np.bool_
    assert plain["no_keys"].shape == (4, 0, 2) and plain["no_keys"].dtype == np.uint32
    np.testing.assert_array_equal(plain["x"], carry["x"])
