"""Running mean / variance of observations (Chan et al. parallel update), for normalisation.

Used by agents that normalise observations inside the learner (as brax does): the
statistics are part of the training carry, so they checkpoint, vmap and shard with it.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class RunningStats:
    mean: jax.Array  # [*obs_shape]
    var: jax.Array  # [*obs_shape]
    count: jax.Array  # [] float32, number of samples seen


def init_stats(obs_shape: tuple[int, ...]) -> RunningStats:
    return RunningStats(
        mean=jnp.zeros(obs_shape, jnp.float32),
        var=jnp.ones(obs_shape, jnp.float32),
        count=jnp.asarray(1e-4, jnp.float32),
    )


def update_stats(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Fold a batch ``[B, *obs_shape]`` into the statistics."""
    batch = batch.reshape((-1,) + stats.mean.shape).astype(jnp.float32)
    b_mean = jnp.mean(batch, axis=0)
    b_var = jnp.var(batch, axis=0)
    b_count = jnp.asarray(batch.shape[0], jnp.float32)
    total = stats.count + b_count
    delta = b_mean - stats.mean
    mean = stats.mean + delta * b_count / total
    m2 = stats.var * stats.count + b_var * b_count + delta**2 * stats.count * b_count / total
    return RunningStats(mean=mean, var=m2 / total, count=total)


def normalize(stats: RunningStats, x: jax.Array, clip: float = 10.0) -> jax.Array:
    """``clip((x - mean) / sqrt(var + 1e-8), -clip, clip)``."""
    return jnp.clip((x - stats.mean) / jnp.sqrt(stats.var + 1e-8), -clip, clip)


__all__ = ["RunningStats", "init_stats", "normalize", "update_stats"]
