"""Replay buffer (against a Python ring-buffer reference) and target-network updates."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl.replay import Transition, add_batch, init_buffer, sample
from jaxrl.targets import periodic_update, polyak_update


class PyRing:
    """Reference: a Python list ring buffer with the same write order."""

    def __init__(self, capacity):
        self.capacity, self.items, self.pos = capacity, [None] * capacity, 0
        self.size = 0

    def add(self, batch):
        for item in batch:
            self.items[self.pos] = item
            self.pos = (self.pos + 1) % self.capacity
            self.size = min(self.size + 1, self.capacity)


def _transitions(start, num):
    ids = np.arange(start, start + num, dtype=np.float32)
    return Transition(
        obs=jnp.stack([ids, -ids], axis=-1),  # [B, 2]
        action=jnp.asarray(ids.astype(np.int32) % 3),
        reward=jnp.asarray(ids * 0.5),
        next_obs=jnp.stack([ids + 1, -ids - 1], axis=-1),
        terminated=jnp.asarray(ids.astype(np.int32) % 4 == 0),
    )


def _example():
    return Transition(
        obs=jnp.zeros(2),
        action=jnp.zeros((), jnp.int32),
        reward=jnp.zeros(()),
        next_obs=jnp.zeros(2),
        terminated=jnp.zeros((), bool),
    )


@pytest.mark.parametrize("use_jit", [False, True])
def test_add_matches_python_ring_buffer_with_wraparound(use_jit):
    capacity = 7
    buffer = init_buffer(_example(), capacity)
    ref = PyRing(capacity)
    add = jax.jit(add_batch) if use_jit else add_batch
    start = 0
    for num in [3, 5, 7, 5, 3]:  # wraps around several times, including a full batch
        buffer = add(buffer, _transitions(start, num))
        ref.add([float(i) for i in range(start, start + num)])
        start += num
        assert int(buffer.pos) == ref.pos
        assert int(buffer.size) == ref.size
        ids = np.asarray(buffer.data.reward)[: ref.size] / 0.5
        np.testing.assert_array_equal(ids, np.asarray(ref.items[: ref.size], np.float32))
        np.testing.assert_array_equal(np.asarray(buffer.data.obs)[: ref.size, 0], ids)
        np.testing.assert_array_equal(np.asarray(buffer.data.next_obs)[: ref.size, 1], -ids - 1)
        np.testing.assert_array_equal(np.asarray(buffer.data.action)[: ref.size], ids % 3)
        np.testing.assert_array_equal(np.asarray(buffer.data.terminated)[: ref.size], ids % 4 == 0)
    assert buffer.data.action.dtype == jnp.int32 and buffer.data.terminated.dtype == jnp.bool_


def test_partial_fill_keeps_empty_slots_and_size():
    buffer = add_batch(init_buffer(_example(), 10), _transitions(1, 4))
    assert int(buffer.size) == 4 and int(buffer.pos) == 4
    np.testing.assert_array_equal(
        np.asarray(buffer.data.reward), [0.5, 1, 1.5, 2, 0, 0, 0, 0, 0, 0]
    )


def test_sample_is_uniform_over_filled_slots_only():
    buffer = init_buffer(_example(), 16)
    buffer = add_batch(buffer, _transitions(0, 10))  # 10 of 16 slots filled
    batch = jax.jit(sample, static_argnums=2)(buffer, jax.random.key(0), 20_000)
    ids = np.asarray(batch.reward) / 0.5
    counts = np.bincount(ids.astype(int), minlength=16)
    assert counts[10:].sum() == 0  # never an unfilled slot
    assert np.all(counts[:10] > 0)  # support = all filled slots
    np.testing.assert_allclose(counts[:10] / 20_000, 0.1, atol=0.01)  # uniform (~5 sigma)
    # Each sampled item is a consistent transition (all fields from the same slot).
    np.testing.assert_array_equal(np.asarray(batch.obs)[:, 0], ids)
    np.testing.assert_array_equal(np.asarray(batch.next_obs)[:, 0], ids + 1)


def test_sample_after_wraparound_covers_whole_buffer():
    buffer = add_batch(init_buffer(_example(), 5), _transitions(0, 5))
    buffer = add_batch(buffer, _transitions(5, 3))  # ids 5..7 overwrite 0..2
    ids = np.asarray(sample(buffer, jax.random.key(1), 2_000).reward) / 0.5
    assert set(ids.astype(int)) == {3, 4, 5, 6, 7}


def test_add_batch_rejects_oversized_batch():
    with pytest.raises(ValueError, match="capacity"):
        add_batch(init_buffer(_example(), 3), _transitions(0, 4))
    with pytest.raises(ValueError, match="capacity"):
        init_buffer(_example(), 0)


def test_vmapped_buffers_equal_individual_buffers():
    """A batch of buffers (one per seed) behaves like each buffer alone."""
    keys = jax.random.split(jax.random.key(2), 3)

    def run(key):
        buffer = init_buffer(_example(), 6)
        for start in (0, 4):  # second add wraps around
            noise = jax.random.normal(jax.random.fold_in(key, start), (4,))
            batch = _transitions(start, 4)._replace(reward=noise)
            buffer = add_batch(buffer, batch)
        return buffer, sample(buffer, key, 5)

    batched_buffer, batched_sample = jax.jit(jax.vmap(run))(keys)
    run_single = jax.jit(run)
    for i, key in enumerate(keys):
        single_buffer, single_sample = run_single(key)
        for got, want in zip(
            jax.tree.leaves((batched_buffer, batched_sample)),
            jax.tree.leaves((single_buffer, single_sample)),
            strict=True,
        ):
            np.testing.assert_array_equal(np.asarray(got[i]), np.asarray(want))


def test_polyak_update_hand_computed():
    target = {"w": jnp.array([0.0, 10.0]), "b": jnp.array(4.0)}
    online = {"w": jnp.array([1.0, 20.0]), "b": jnp.array(0.0)}
    new = polyak_update(target, online, 0.1)
    np.testing.assert_allclose(new["w"], [0.1, 11.0], rtol=1e-6)
    np.testing.assert_allclose(new["b"], 3.6, rtol=1e-6)
    hard = polyak_update(target, online, 1.0)
    np.testing.assert_array_equal(hard["w"], online["w"])
    # tau may be traced (vmapped over a sweep).
    taus = jnp.array([0.0, 0.5, 1.0])
    swept = jax.vmap(polyak_update, in_axes=(None, None, 0))(target, online, taus)
    np.testing.assert_allclose(swept["b"], [4.0, 2.0, 0.0])


def test_periodic_update_copies_only_on_period():
    target, online = jnp.array(0.0), jnp.array(1.0)
    got = [float(jax.jit(periodic_update)(target, online, step, 3)) for step in range(1, 8)]
    assert got == [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]
    np.testing.assert_allclose(periodic_update(target, online, 6, 3, tau=0.25), 0.25)
