"""Policy-gradient losses (scalars to minimise), with optional masks over the batch.

Every function reduces with :func:`masked_mean` over all axes of its inputs, so callers
can pass ``[B]`` or ``[T, B]`` arrays alike; the inputs of one loss (and its mask) must have
equal shapes (checked with ``chex`` before tracing). Advantages and targets are treated as
constants (``stop_gradient``).
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def _check_same_shape(*arrays: jax.Array | None) -> None:
    chex.assert_equal_shape([a for a in arrays if a is not None])


def masked_mean(x: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Mean of ``x`` over the entries where ``mask`` is true (all entries if ``None``)."""
    _check_same_shape(x, mask)
    if mask is None:
        return jnp.mean(x)
    mask = jnp.asarray(mask, x.dtype)
    return jnp.sum(x * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def normalize_advantages(
    advantages: jax.Array,
    mask: jax.Array | None = None,
    axis_name: str | None = None,
    eps: float = 1e-8,
) -> jax.Array:
    """``(A - mean) / (std + eps)``; statistics are ``pmean``-ed over ``axis_name`` if set."""
    mean = masked_mean(advantages, mask)
    if axis_name is not None:
        mean = jax.lax.pmean(mean, axis_name)
    var = masked_mean((advantages - mean) ** 2, mask)
    if axis_name is not None:
        var = jax.lax.pmean(var, axis_name)
    return (advantages - mean) / (jnp.sqrt(var) + eps)


def policy_gradient_loss(
    log_prob: jax.Array,
    advantages: jax.Array,
    mask: jax.Array | None = None,
) -> jax.Array:
    """``-mean(A * log pi(a|s))``: its gradient is the score-function (REINFORCE) estimator.

    Williams (1992); Sutton & Barto eq. 13.8 with ``A = gamma^t (G_t - b(s_t))``.
    """
    _check_same_shape(log_prob, advantages, mask)
    return -masked_mean(jax.lax.stop_gradient(advantages) * log_prob, mask)


def ppo_clip_loss(
    log_prob: jax.Array,
    old_log_prob: jax.Array,
    advantages: jax.Array,
    clip_eps: float | jax.Array,
    mask: jax.Array | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """PPO's clipped surrogate (Schulman et al. 2017, eq. 7), negated.

    ``-mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A))`` with
    ``rho = exp(log_prob - old_log_prob)``. Returns ``(loss, aux)`` where ``aux`` holds
    ``approx_kl`` (the ``(rho - 1) - log rho`` estimator) and ``clip_fraction``.
    """
    _check_same_shape(log_prob, old_log_prob, advantages, mask)
    advantages = jax.lax.stop_gradient(advantages)
    old_log_prob = jax.lax.stop_gradient(old_log_prob)
    log_ratio = log_prob - old_log_prob
    ratio = jnp.exp(log_ratio)
    surrogate = jnp.minimum(
        ratio * advantages, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantages
    )
    aux = {
        "approx_kl": masked_mean(jax.lax.stop_gradient((ratio - 1.0) - log_ratio), mask),
        "clip_fraction": masked_mean(
            (jnp.abs(jax.lax.stop_gradient(ratio) - 1.0) > clip_eps).astype(jnp.float32), mask
        ),
    }
    return -masked_mean(surrogate, mask), aux


def value_loss(
    values: jax.Array,
    targets: jax.Array,
    mask: jax.Array | None = None,
) -> jax.Array:
    """``0.5 * mean((V(s) - target)^2)``."""
    _check_same_shape(values, targets, mask)
    return 0.5 * masked_mean((values - jax.lax.stop_gradient(targets)) ** 2, mask)


def entropy_loss(entropy: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """``-mean(H)``: add ``ent_coef * entropy_loss`` to a loss to encourage exploration."""
    return -masked_mean(entropy, mask)


__all__ = [
    "entropy_loss",
    "masked_mean",
    "normalize_advantages",
    "policy_gradient_loss",
    "ppo_clip_loss",
    "value_loss",
]
