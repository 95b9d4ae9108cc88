"""Data-parallel helpers of the on-policy agents.

With ``axis_name`` set (a ``vmap``/``shard_map`` axis over replicas that each run their own
slice of the envs) :func:`replica_key` decorrelates the env streams, and gradients and
statistics are averaged with ``lax.pmean``/``psum``; with ``axis_name=None`` every helper is
the identity (single device).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from jaxrl.running_stats import RunningStats, merge_moments, update_stats


def pmean(x: Any, axis_name: str | None) -> Any:
    """``lax.pmean`` over ``axis_name`` (identity when ``None``), for pytrees."""
    return x if axis_name is None else jax.lax.pmean(x, axis_name)


def psum(x: Any, axis_name: str | None) -> Any:
    """``lax.psum`` over ``axis_name`` (identity when ``None``), for pytrees."""
    return x if axis_name is None else jax.lax.psum(x, axis_name)


def replica_key(key: jax.Array, axis_name: str | None) -> jax.Array:
    """``key`` folded with the replica index, so replicas sample different env streams."""
    return key if axis_name is None else jax.random.fold_in(key, jax.lax.axis_index(axis_name))


def update_obs_stats(stats: RunningStats, obs: jax.Array, axis_name: str | None) -> RunningStats:
    """Fold ``obs [..., *obs]`` into ``stats``; with ``axis_name`` the batch is the union of
    every replica's (equal-sized) batch, so all replicas keep identical statistics."""
    if axis_name is None:
        return update_stats(stats, obs)
    batch = obs.reshape((-1,) + stats.mean.shape)
    b_mean = jax.lax.pmean(jnp.mean(batch, axis=0), axis_name)
    b_var = jax.lax.pmean(jnp.mean((batch - b_mean) ** 2, axis=0), axis_name)
    b_count = jax.lax.psum(jnp.asarray(batch.shape[0], jnp.float32), axis_name)
    return merge_moments(stats, b_mean, b_var, b_count)


__all__ = ["pmean", "psum", "replica_key", "update_obs_stats"]
