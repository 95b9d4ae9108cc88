"""Behaviour policies over a row of action values: epsilon-greedy and Boltzmann (softmax).

Every policy is a function of one row ``q [A]`` returning action probabilities ``[A]``;
:func:`sample_action` draws from them by inverse CDF with one uniform number, so a step of
any policy costs one random number (the same trick as
:func:`envs.tabular.sample_successor`). Batched callers ``vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def greedy_probs(q: jax.Array) -> jax.Array:
    """Uniform over the maximisers of ``q [..., A]`` (exact ties; argmax ties broken at random)."""
    is_max = q >= jnp.max(q, axis=-1, keepdims=True)
    return is_max / jnp.sum(is_max, axis=-1, keepdims=True).astype(q.dtype)


def epsilon_greedy_probs(q: jax.Array, epsilon: float | jax.Array) -> jax.Array:
    """``pi(a) = epsilon / A + (1 - epsilon) [a in argmax q] / |argmax q|`` -> ``[..., A]``.

    Sutton & Barto (2018), Sec. 5.4; greedy ties share the greedy mass equally.
    """
    num_actions = q.shape[-1]
    return epsilon / num_actions + (1.0 - epsilon) * greedy_probs(q)


def boltzmann_probs(q: jax.Array, temperature: float | jax.Array) -> jax.Array:
    """Softmax ``pi(a) = exp(q_a / T) / sum_b exp(q_b / T)`` -> ``[..., A]`` (Sec. 2.8, 13.1)."""
    return jax.nn.softmax(q / temperature, axis=-1)


def behaviour_probs(
    q: jax.Array, epsilon: float | jax.Array, temperature: float | jax.Array | None
) -> jax.Array:
    """Boltzmann when ``temperature`` is set (structural: ``None`` or not), else epsilon-greedy."""
    if temperature is None:
        return epsilon_greedy_probs(q, epsilon)
    return boltzmann_probs(q, temperature)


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
