"""Advantage and return targets of a rollout, per env: ``[T, N]`` in, ``[T, N]`` out.

The single-trajectory recursions live in :mod:`jaxrl.returns` (``[T]``); the functions here
``vmap`` them over the env axis of a :class:`~jaxrl.agents.on_policy.rollout.Trajectory`
(axis 1) with :func:`over_envs`, keeping ``terminated`` (no bootstrap) and ``truncated``
(bootstrap from ``V(final_obs)``) apart. The end of a rollout segment bootstraps like a
truncation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from jaxrl.returns import discounted_returns, gae_advantages, lambda_returns


def over_envs(fn: Callable[..., jax.Array], *arrays: jax.Array, **shared: Any) -> jax.Array:
    """``fn(*columns, **shared)`` of every env: ``fn`` of ``[T]`` arrays mapped over axis 1 of
    ``arrays`` (each ``[T, N]``), the keyword arguments (scalars, possibly traced) shared by
    all envs; output ``[T, N]``."""
    return jax.vmap(functools.partial(fn, **shared), in_axes=1, out_axes=1)(*arrays)


def gae(
    reward: jax.Array,
    value: jax.Array,
    next_value: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
    gamma: float | jax.Array,
    gae_lambda: float | jax.Array,
) -> jax.Array:
    """GAE advantages (Schulman et al. 2016, eq. 16) per env, arrays ``[T, N] -> [T, N]``;
    value targets are ``advantage + value`` (the lambda-returns)."""
    return over_envs(
        gae_advantages,
        reward,
        value,
        next_value,
        terminated,
        truncated,
        gamma=gamma,
        lambda_=gae_lambda,
    )


def lambda_targets(
    reward: jax.Array,
    next_value: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
    gamma: float | jax.Array,
    lambda_: float | jax.Array,
) -> jax.Array:
    """Lambda-returns (Sutton & Barto eq. 12.18, recursive form) per env, arrays ``[T, N] ->
    [T, N]``."""
    return over_envs(
        lambda_returns, reward, next_value, terminated, truncated, gamma=gamma, lambda_=lambda_
    )


def monte_carlo_returns(
    reward: jax.Array,
    next_value: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
    gamma: float | jax.Array,
) -> jax.Array:
    """Discounted Monte-Carlo returns to each episode's end per env, arrays ``[T, N] -> [T,
    N]`` (``next_value`` used only where truncated and at the segment's end)."""
    return over_envs(discounted_returns, reward, next_value, terminated, truncated, gamma=gamma)


def first_episode_mask(done: jax.Array) -> jax.Array:
    """``[T, N]`` true up to and including each column's first ``done``."""
    done = done.astype(jnp.int32)
    return (jnp.cumsum(done, axis=0) - done) == 0


__all__ = ["first_episode_mask", "gae", "lambda_targets", "monte_carlo_returns", "over_envs"]
