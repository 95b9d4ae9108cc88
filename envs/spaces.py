"""Observation and action spaces (gymnax-style, pure and jittable)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Discrete(NamedTuple):
    """Integers ``0 .. n - 1``."""

    n: int
    dtype: jnp.dtype = jnp.int32

    @property
    def shape(self) -> tuple[int, ...]:
        return ()

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, (), 0, self.n, dtype=self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        return jnp.logical_and(x >= 0, x < self.n)


class Box(NamedTuple):
    """Real vectors in ``[low, high]`` (bounds broadcast to ``shape``)."""

    low: jax.Array | float
    high: jax.Array | float
    shape: tuple[int, ...]
    dtype: jnp.dtype = jnp.float32

    def sample(self, key: jax.Array) -> jax.Array:
        low = jnp.broadcast_to(jnp.asarray(self.low, self.dtype), self.shape)
        high = jnp.broadcast_to(jnp.asarray(self.high, self.dtype), self.shape)
        finite_low = jnp.where(jnp.isfinite(low), low, -1.0)
        finite_high = jnp.where(jnp.isfinite(high), high, 1.0)
        return jax.random.uniform(key, self.shape, self.dtype, finite_low, finite_high)

    def contains(self, x: jax.Array) -> jax.Array:
        return jnp.all(jnp.logical_and(x >= self.low, x <= self.high))


Space = Discrete | Box

__all__ = ["Box", "Discrete", "Space"]
