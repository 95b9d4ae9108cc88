"""Advantage and return targets of a rollout, per env: ``[T, N]`` in, ``[T, N]`` out.

The single-trajectory recursions live in :mod:`jaxrl.returns` (``[T]``); the functions here
``vmap`` them over the env axis of a :class:`~jaxrl.agents.on_policy.rollout.Trajectory`
(axis 1), keeping ``terminated`` (no bootstrap) and ``truncated`` (bootstrap from
``V(final_obs)``) apart. The end of a rollout segment bootstraps like a truncation.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxrl.returns import discounted_returns, gae_advantages, lambda_returns


def over_envs(fn: Callable[..., jax.Array], num_arrays: int, num_scalars: int) -> Callable:
    """``fn`` of ``num_arrays`` ``[T]`` arrays then ``num_scalars`` shared scalars, mapped over
    axis 1 of ``[T, N]`` arrays (output ``[T, N]``)."""
    in_axes = (1,) * num_arrays + (None,) * num_scalars
    return jax.vmap(fn, in_axes=in_axes, out_axes=1)


def gae(
    reward: jax.Array,  # [T, N]
    value: jax.Array,  # [T, N] V(s_t)
    next_value: jax.Array,  # [T, N] V(s'_t) of final_obs
    terminated: jax.Array,  # [T, N] bool
    truncated: jax.Array,  # [T, N] bool
    gamma: float | jax.Array,
    gae_lambda: float | jax.Array,
) -> jax.Array:
    """GAE advantages ``[T, N]`` (Schulman et al. 2016, eq. 16); value targets are
    ``advantage + value`` (the lambda-returns)."""
    fn = over_envs(gae_advantages, 5, 2)
    return fn(reward, value, next_value, terminated, truncated, gamma, gae_lambda)


def lambda_targets(
    reward: jax.Array,  # [T, N]
    next_value: jax.Array,  # [T, N] V(s'_t) of final_obs
    terminated: jax.Array,  # [T, N] bool
    truncated: jax.Array,  # [T, N] bool
    gamma: float | jax.Array,
    lambda_: float | jax.Array,
) -> jax.Array:
    """Lambda-returns ``[T, N]`` (Sutton & Barto eq. 12.18, recursive form)."""
    fn = over_envs(lambda_returns, 4, 2)
    return fn(reward, next_value, terminated, truncated, gamma, lambda_)


def monte_carlo_returns(
    reward: jax.Array,  # [T, N]
    next_value: jax.Array,  # [T, N] V(s'_t), used only where truncated or at the end
    terminated: jax.Array,  # [T, N] bool
    truncated: jax.Array,  # [T, N] bool
    gamma: float | jax.Array,
) -> jax.Array:
    """Discounted Monte-Carlo returns ``G_t`` ``[T, N]`` to each episode's end."""
    fn = over_envs(discounted_returns, 4, 1)
    return fn(reward, next_value, terminated, truncated, gamma)


def first_episode_mask(done: jax.Array) -> jax.Array:
    """``[T, N]`` true up to and including each column's first ``done``."""
    done = done.astype(jnp.int32)
    return (jnp.cumsum(done, axis=0) - done) == 0


__all__ = ["first_episode_mask", "gae", "lambda_targets", "monte_carlo_returns", "over_envs"]
