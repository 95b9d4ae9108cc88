"""On-device replay buffer: a fixed-capacity ring buffer stored as a pytree.

The buffer is a :class:`ReplayBuffer` pytree whose ``data`` leaves carry a leading
``[capacity]`` axis, so it lives in the training carry and ``jit``/``vmap``/``scan`` treat it
like any other array state (a vmapped batch of seeds holds one buffer per seed)::

    buffer = init_buffer(example_transition, capacity)   # example has no batch axis
    buffer = add_batch(buffer, transitions)               # leaves [B, ...], B <= capacity
    batch = sample(buffer, key, batch_size)               # leaves [batch_size, ...]

Writes go to consecutive slots ``pos, pos + 1, ...`` modulo ``capacity`` (the oldest entries
are overwritten first); :func:`sample` draws indices uniformly with replacement from the
``size`` filled slots.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp

from jaxrl.config import check_positive_int


class Transition(NamedTuple):
    """One environment transition (leaves gain ``[B]`` / ``[capacity]`` axes when stacked).

    ``next_obs`` is the observation the step reached *before* any auto-reset (the wrapper's
    ``info["final_obs"]``), so truncated steps bootstrap from the right state; ``terminated``
    marks true terminals (no bootstrap).
    """

    obs: jax.Array  # [*obs_shape]
    action: jax.Array  # [] int (discrete) or [A] float (continuous)
    reward: jax.Array  # [] float32
    next_obs: jax.Array  # [*obs_shape]
    terminated: jax.Array  # [] bool


@flax.struct.dataclass
class ReplayBuffer:
    data: Any  # pytree (usually a Transition), leaves [capacity, ...]
    pos: jax.Array  # [] int32, next slot to write
    size: jax.Array  # [] int32, number of filled slots (<= capacity)

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init_buffer(example: Any, capacity: int) -> ReplayBuffer:
    """An empty buffer for items shaped like ``example`` (one item, no batch axis)."""
    check_positive_int("capacity", capacity)
    data = jax.tree.map(
        lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example
    )
    return ReplayBuffer(data=data, pos=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add_batch(buffer: ReplayBuffer, batch: Any) -> ReplayBuffer:
    """Write a batch (leaves ``[B, ...]``) to slots ``pos .. pos + B - 1`` (mod capacity)."""
    capacity = buffer.capacity
    leaves = jax.tree.leaves(batch)
    num = leaves[0].shape[0]
    if any(x.shape[0] != num for x in leaves):
        raise ValueError(
            f"add_batch: leaves disagree on the batch size: {[x.shape for x in leaves]}"
        )
    if num > capacity:
        raise ValueError(f"add_batch: batch of {num} items exceeds the capacity {capacity}")
    idx = (buffer.pos + jnp.arange(num, dtype=jnp.int32)) % capacity
    data = jax.tree.map(lambda d, x: d.at[idx].set(x.astype(d.dtype)), buffer.data, batch)
    return ReplayBuffer(
        data=data,
        pos=(buffer.pos + num) % capacity,
        size=jnp.minimum(buffer.size + num, capacity),
    )


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Any:
    """``batch_size`` items drawn uniformly with replacement from the filled slots.

    An empty buffer returns copies of slot 0 (zeros); callers only learn once it is filled.
    """
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[idx], buffer.data)


__all__ = ["ReplayBuffer", "Transition", "add_batch", "init_buffer", "sample"]
