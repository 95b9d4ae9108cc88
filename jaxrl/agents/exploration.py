"""Exploration actions, each from one random draw.

:func:`epsilon_greedy` samples the epsilon-greedy distribution ``pi(a) = epsilon / A +
(1 - epsilon) [a = argmax q]`` as one categorical (Gumbel-max) draw instead of a coin flip
plus a separate uniform action (which costs three more PRNG calls in ``jax.random.randint``);
:func:`uniform_actions` draws the uniform random actions of a space the same way. Both draw
the same random bits from the same key for a ``Discrete(A)`` space (``[N, A]`` Gumbel
variables), so a caller choosing between them with a *non-random* switch (the off-policy
warm-up) may pass both one key and XLA computes the draw once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.spaces import Box, Discrete


def epsilon_greedy(key: jax.Array, q: jax.Array, epsilon: jax.Array | float) -> jax.Array:
    """``argmax_a q`` with probability ``1 - epsilon``, else a uniform action; ``q [..., A]
    -> [...]`` int32 (ties go to the first maximum, as ``jnp.argmax``)."""
    num_actions = q.shape[-1]
    greedy = jax.nn.one_hot(jnp.argmax(q, axis=-1), num_actions, dtype=jnp.float32)
    probs = epsilon / num_actions + (1.0 - epsilon) * greedy  # [..., A]
    return jax.random.categorical(key, jnp.log(probs)).astype(jnp.int32)


def uniform_actions(space: Discrete | Box, key: jax.Array, num: int) -> jax.Array:
    """``num`` uniform random actions: ``[num]`` int32 of ``Discrete(n)``, or ``[num, *shape]``
    float32 in ``[-1, 1]`` (the agents' action range for a ``Box``)."""
    if isinstance(space, Discrete):
        logits = jnp.zeros((num, int(space.n)), jnp.float32)
        return jax.random.categorical(key, logits).astype(jnp.int32)
    return jax.random.uniform(key, (num,) + tuple(space.shape), jnp.float32, -1.0, 1.0)


__all__ = ["epsilon_greedy", "uniform_actions"]
