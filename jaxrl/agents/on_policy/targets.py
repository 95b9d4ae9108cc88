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


# GAE advantages (Schulman et al. 2016, eq. 16) per env: ``gae(reward, value, next_value,
# terminated, truncated, gamma, gae_lambda)``, arrays [T, N] -> [T, N]; value targets are
# ``advantage + value`` (the lambda-returns).
gae = over_envs(gae_advantages, 5, 2)

# Lambda-returns (Sutton & Barto eq. 12.18, recursive form) per env: ``lambda_targets(reward,
# next_value, terminated, truncated, gamma, lambda_)``, arrays [T, N] -> [T, N].
lambda_targets = over_envs(lambda_returns, 4, 2)

# Discounted Monte-Carlo returns to each episode's end per env: ``monte_carlo_returns(
# reward, next_value, terminated, truncated, gamma)``, arrays [T, N] -> [T, N]
# (``next_value`` used only where truncated and at the segment's end).
monte_carlo_returns = over_envs(discounted_returns, 4, 1)


def first_episode_mask(done: jax.Array) -> jax.Array:
    """``[T, N]`` true up to and including each column's first ``done``."""
    done = done.astype(jnp.int32)
    return (jnp.cumsum(done, axis=0) - done) == 0


__all__ = ["first_episode_mask", "gae", "lambda_targets", "monte_carlo_returns", "over_envs"]
