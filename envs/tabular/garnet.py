"""Random Garnet MDPs (Archibald, McKinnon & Thomas 1995, "On the generation of Markov
decision processes", J. Operational Research Society 46(3)), in pure JAX.

``Garnet(S, A, b)``: for every ``(s, a)``, ``b`` distinct successors drawn uniformly without
replacement from the ``S`` states, with probabilities from a flat Dirichlet (the unit interval
cut at ``b - 1`` uniform points, as in the paper). Rewards ``r(s, a) ~ U(0, 1)``, one per pair
(``R[s, a, s'] = r(s, a)`` for every successor), as in Bhatnagar et al. (2009), "Natural
actor-critic algorithms". No terminal states; ``init`` is uniform.

Successors are drawn with Floyd's algorithm (exactly uniform ``b``-subsets, ``O(b^2)`` work
per pair, no ``[S, A, S]`` array), so :func:`garnet_sparse` builds ``S = 10^6`` directly,
and :func:`garnet` is its dense form (same key -> same MDP). Both are jitted with the sizes
(Python ints) static; the key and ``gamma`` may be traced:
``jax.vmap(lambda k: garnet(k, S, A, b))(keys)`` works.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from envs.tabular.mdp import TabularMDP
from envs.tabular.sparse import SparseMDP


def _float_dtype():
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


def _check(num_states, num_actions, branching, gamma) -> None:
    for name, v in (
        ("num_states", num_states),
        ("num_actions", num_actions),
        ("branching", branching),
    ):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"garnet: {name} must be a positive Python int, got {v!r}")
    if branching > num_states:
        raise ValueError(f"garnet: branching ({branching}) must be <= num_states ({num_states})")
    try:
        g = float(gamma)
    except jax.errors.ConcretizationTypeError:
        return  # traced (a sweep over gamma): checked by whoever built the sweep
    except TypeError:
        raise ValueError(f"garnet: gamma must be a scalar, got {gamma!r}") from None
    if not 0.0 <= g <= 1.0:
        raise ValueError(f"garnet: gamma must be in [0, 1], got {gamma!r}")


def _uniform01(bits: jax.Array, dtype) -> jax.Array:
    """Uniform floats in the open interval ``(0, 1)`` from uint32 bits (24-bit grid)."""
    return ((bits >> 8).astype(dtype) + 0.5) * 2.0**-24


def _successors(bits: jax.Array, S: int, b: int) -> jax.Array:
    """``[S, A, b]`` int32: a uniform ``b``-subset of ``0..S-1`` per pair (Floyd's algorithm).

    ``bits [b, S, A]`` uint32; ``bits % (j + 1)`` has a modulo bias below ``S / 2^32``.
    """
    chosen = jnp.zeros((*bits.shape[1:], b), jnp.int32)
    for i, j in enumerate(range(S - b, S)):
        t = (bits[i] % jnp.uint32(j + 1)).astype(jnp.int32)
        taken = jnp.any(chosen[..., :i] == t[..., None], axis=-1)
        chosen = chosen.at[..., i].set(jnp.where(taken, j, t))
    return chosen


_SIZES = ("num_states", "num_actions", "branching")


@partial(jax.jit, static_argnames=_SIZES)
def _garnet_sparse(key, num_states: int, num_actions: int, branching: int, gamma) -> SparseMDP:
    S, A, b = num_states, num_actions, branching
    dtype = _float_dtype()
    # One draw of random bits for everything: a single threefry call compiles ~3x faster.
    bits = jax.random.bits(key, (2 * b + 1, S, A), jnp.uint32)
    next_states = _successors(bits[:b], S, b)
    gaps = -jnp.log(jnp.moveaxis(_uniform01(bits[b : 2 * b], dtype), 0, -1))  # Exp(1) > 0
    probs = gaps / jnp.sum(gaps, axis=-1, keepdims=True)  # flat Dirichlet, no zero entry
    r = _uniform01(bits[2 * b], dtype)  # U(0, 1)
    return SparseMDP(
        next_states=next_states,
        probs=probs,
        rewards=jnp.broadcast_to(r[..., None], (S, A, b)),
        gamma=jnp.asarray(gamma, dtype),
        terminal=jnp.zeros((S,), bool),
        init=jnp.full((S,), 1.0 / S, dtype),
    )


@partial(jax.jit, static_argnames=_SIZES)
def _garnet(key, num_states: int, num_actions: int, branching: int, gamma) -> TabularMDP:
    sp = _garnet_sparse(key, num_states, num_actions, branching, gamma)
    S, A = num_states, num_actions
    s_idx = jnp.arange(S)[:, None, None]
    a_idx = jnp.arange(A)[None, :, None]
    P = jnp.zeros((S, A, S), sp.probs.dtype).at[s_idx, a_idx, sp.next_states].set(sp.probs)
    R = jnp.where(P > 0, sp.rewards[..., :1], 0.0)
    return TabularMDP(P=P, R=R, gamma=sp.gamma, terminal=sp.terminal, init=sp.init)


def garnet_sparse(
    key: jax.Array, num_states: int, num_actions: int, branching: int, gamma=0.9
) -> SparseMDP:
    """A Garnet MDP as a :class:`SparseMDP` with ``K = branching``: ``O(S A b)`` memory."""
    _check(num_states, num_actions, branching, gamma)
    return _garnet_sparse(key, num_states, num_actions, branching, gamma)


def garnet(
    key: jax.Array, num_states: int, num_actions: int, branching: int, gamma=0.9
) -> TabularMDP:
    """A dense Garnet MDP: ``P [S, A, S]`` with exactly ``branching`` non-zeros per row.

    Equals the dense form of :func:`garnet_sparse` with the same arguments.
    """
    _check(num_states, num_actions, branching, gamma)
    return _garnet(key, num_states, num_actions, branching, gamma)


def garnet_from_seed(
    seed: int = 0,
    num_states: int = 100,
    num_actions: int = 4,
    branching: int = 5,
    gamma: float = 0.9,
) -> TabularMDP:
    """``garnet(jax.random.key(seed), ...)``: the registry's ``"garnet"`` (Garnet(100, 4, 5))."""
    if not isinstance(seed, int):
        raise ValueError(f"garnet_from_seed: seed must be an int, got {seed!r}")
    return garnet(jax.random.key(seed), num_states, num_actions, branching, gamma)


__all__ = ["garnet", "garnet_from_seed", "garnet_sparse"]
