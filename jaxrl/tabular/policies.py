"""Behaviour policies over a row of action values: epsilon-greedy and Boltzmann (softmax).

Every policy is a function of one row ``q [A]`` returning action probabilities ``[A]``;
:func:`sample_action` draws from them by inverse CDF with one uniform number, so a step of
any policy costs one random number (the same trick as
:func:`envs.tabular.sample_successor`). Batched callers ``vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _masked(q: jax.Array, legal: jax.Array | None) -> jax.Array:
    return q if legal is None else jnp.where(legal, q, -jnp.inf)


def greedy_probs(q: jax.Array, legal: jax.Array | None = None) -> jax.Array:
    """Uniform over the maximisers of ``q [..., A]`` (exact ties; argmax ties broken at random).

    ``legal [..., A]`` (bool, optional) restricts the choice to legal actions.
    """
    q = _masked(q, legal)
    is_max = q >= jnp.max(q, axis=-1, keepdims=True)
    return is_max / jnp.sum(is_max, axis=-1, keepdims=True).astype(q.dtype)


def epsilon_greedy_probs(
    q: jax.Array, epsilon: float | jax.Array, legal: jax.Array | None = None
) -> jax.Array:
    """``pi(a) = epsilon / A + (1 - epsilon) [a in argmax q] / |argmax q|`` -> ``[..., A]``.

    Sutton & Barto (2018), Sec. 5.4; greedy ties share the greedy mass equally. With
    ``legal``, ``A`` is the number of legal actions and illegal ones get probability 0.
    """
    if legal is None:
        explore = jnp.full(q.shape, 1.0 / q.shape[-1], q.dtype)
    else:
        explore = legal / jnp.sum(legal, axis=-1, keepdims=True).astype(q.dtype)
    return epsilon * explore + (1.0 - epsilon) * greedy_probs(q, legal)


def boltzmann_probs(
    q: jax.Array, temperature: float | jax.Array, legal: jax.Array | None = None
) -> jax.Array:
    """Softmax ``pi(a) = exp(q_a / T) / sum_b exp(q_b / T)`` -> ``[..., A]`` (Sec. 2.8, 13.1)."""
    return jax.nn.softmax(_masked(q / temperature, legal), axis=-1)


def behaviour_probs(
    q: jax.Array,
    epsilon: float | jax.Array,
    temperature: float | jax.Array | None,
    legal: jax.Array | None = None,
) -> jax.Array:
    """Boltzmann when ``temperature`` is set (structural: ``None`` or not), else epsilon-greedy."""
    if temperature is None:
        return epsilon_greedy_probs(q, epsilon, legal)
    return boltzmann_probs(q, temperature, legal)


def sample_action(probs: jax.Array, u: jax.Array) -> jax.Array:
    """Inverse-CDF draw from ``probs [A]`` with ``u ~ U[0, 1)`` -> ``[]`` int32.

    Action ``a`` is returned when ``cdf[a - 1] <= u * cdf[-1] < cdf[a]``, so zero-probability
    actions are never drawn.
    """
    cdf = jnp.cumsum(probs)
    return jnp.sum(cdf[:-1] <= u * cdf[-1]).astype(jnp.int32)


__all__ = [
    "behaviour_probs",
    "boltzmann_probs",
    "epsilon_greedy_probs",
    "greedy_probs",
    "sample_action",
]
