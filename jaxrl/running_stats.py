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


def merge_moments(
    stats: RunningStats, b_mean: jax.Array, b_var: jax.Array, b_count: jax.Array
) -> RunningStats:
    """The statistics of ``stats``' samples together with a batch of ``b_count`` samples of
    mean ``b_mean`` and (population) variance ``b_var`` (``[*obs_shape]`` each): Chan, Golub &
    LeVeque (1979), the pairwise update of the sum of squared deviations."""
    total = stats.count + b_count
    delta = b_mean - stats.mean
    mean = stats.mean + delta * b_count / total
    m2 = stats.var * stats.count + b_var * b_count + delta**2 * stats.count * b_count / total
    return RunningStats(mean=mean, var=m2 / total, count=total)


def update_stats(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Fold a batch ``[B, *obs_shape]`` into the statistics."""
    batch = batch.reshape((-1,) + stats.mean.shape).astype(jnp.float32)
    b_count = jnp.asarray(batch.shape[0], jnp.float32)
    return merge_moments(stats, jnp.mean(batch, axis=0), jnp.var(batch, axis=0), b_count)


def normalize(stats: RunningStats, x: jax.Array, clip: float = 10.0) -> jax.Array:
    """``clip((x - mean) / sqrt(var + 1e-8), -clip, clip)``."""
    return jnp.clip((x - stats.mean) / jnp.sqrt(stats.var + 1e-8), -clip, clip)


__all__ = ["RunningStats", "init_stats", "merge_moments", "normalize", "update_stats"]
