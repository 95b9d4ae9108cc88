"""Bellman backups for dense (:class:`TabularMDP`) and sparse (:class:`SparseMDP`) models.

Everything in :mod:`jaxrl.dp` goes through the few functions here, so each solver has one code
path for both model kinds:

* :func:`expected_next` -- ``E[v(s') | s, a]`` as ``[S, A]`` (the only place that reads ``P``);
* :func:`q_values` -- the Bellman optimality/expectation backup ``q = r + gamma E[v(s')]``;
* :func:`greedy_policy` -- ``argmax_a q`` with deterministic (lowest-index) tie-breaking;
* :func:`policy_chain` -- the Markov chain ``(P_pi, r_pi)`` a policy induces, dense ``[S, S]``
  or sparse ``[S, M]``, and :func:`chain_apply` / :func:`chain_matrix` to use it.

Terminal states are absorbing with zero reward (``make_mdp`` enforces it); backups also read
``v = 0`` there, so any initial ``v`` gives terminal values 0 after one sweep.

Dense sweeps are a batched matrix-vector product over the contiguous ``s'`` axis at full float32
precision (``Precision.HIGHEST``: TF32 on GPUs would lose 13 bits of every value).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from envs.tabular import SparseMDP, TabularMDP
from jaxrl.config import check_policy_rows, is_concrete

Model = TabularMDP | SparseMDP

HIGHEST = jax.lax.Precision.HIGHEST
# Default tie tolerance of ``greedy_policy``, in units of eps(dtype) * max|q|.
TIE_ULPS = 64


def check_model(model: Model, what: str = "model") -> None:
    """Raise unless ``model`` is one unbatched dense or sparse MDP."""
    if isinstance(model, TabularMDP):
        if model.P.ndim != 3:
            raise ValueError(
                f"{what} is a batch of MDPs (P has shape {model.P.shape}); jaxrl.dp functions take "
                "one MDP -- jax.vmap them over the batch"
            )
    elif isinstance(model, SparseMDP):
        if model.next_states.ndim != 3:
            raise ValueError(
                f"{what} is a batch of MDPs (next_states has shape {model.next_states.shape}); "
                "jaxrl.dp functions take one MDP -- jax.vmap them over the batch"
            )
    else:
        raise TypeError(f"{what} must be a TabularMDP or SparseMDP, got {type(model).__name__}")


def mask_terminal(model: Model, v: jax.Array) -> jax.Array:
    """``v`` with terminal states set to 0 (their value by definition)."""
    return jnp.where(model.terminal, jnp.zeros((), v.dtype), v)


def expected_next(model: Model, v: jax.Array) -> jax.Array:
    """``E[v(s') | s, a] = sum_s' P[s, a, s'] v[s']`` -> ``[S, A]``."""
    if isinstance(model, TabularMDP):
        return jnp.einsum("sat,t->sa", model.P, v, precision=HIGHEST)
    return jnp.sum(model.probs * v[model.next_states], axis=-1)


def q_from(model: Model, r: jax.Array, v: jax.Array) -> jax.Array:
    """``q = r + gamma E[v(s')]`` given the precomputed expected reward ``r [S, A]``."""
    return r + model.gamma * expected_next(model, mask_terminal(model, v))


def q_values(model: Model, v: jax.Array) -> jax.Array:
    """Bellman backup ``q[s, a] = sum_s' P[s, a, s'] (R[s, a, s'] + gamma v[s'])`` -> ``[S, A]``.

    Sutton & Barto (2018) eq. 4.6. Loops should precompute ``r = model.expected_reward()`` once
    and call :func:`q_from`, which reads only ``P`` per sweep.
    """
    check_model(model)
    _check_values(model, v)
    return _q_values(model, jnp.asarray(v, model.gamma.dtype))


@jax.jit
def _q_values(model: Model, v: jax.Array) -> jax.Array:
    return q_from(model, model.expected_reward(), v)


def default_tie_tol(q: jax.Array) -> jax.Array:
    """``TIE_ULPS * eps(dtype) * max|q|``: differences below this are treated as ties."""
    return TIE_ULPS * jnp.finfo(q.dtype).eps * jnp.max(jnp.abs(q))


def greedy_policy(q: jax.Array, tol: float | jax.Array | None = None) -> jax.Array:
    """``argmax_a q[..., a]`` -> ``[...]`` int32, breaking ties by the lowest action index.

    Actions within ``tol`` of the best count as tied (float ties: two equally good actions
    rarely compute to the same bits). ``tol`` defaults to ``64 eps(dtype) max|q|``; pass 0 for
    exact ``argmax`` semantics.
    """
    q = jnp.asarray(q)
    if q.ndim < 1 or q.shape[-1] < 1:
        raise ValueError(f"greedy_policy needs q of shape [..., A] with A >= 1, got {q.shape}")
    if tol is None:
        tol = default_tie_tol(q)
    elif is_concrete(tol) and np.any(np.asarray(tol) < 0):
        raise ValueError(f"greedy_policy: tol must be >= 0, got {tol!r}")
    best = jnp.max(q, axis=-1, keepdims=True)
    return jnp.argmax(q >= best - tol, axis=-1).astype(jnp.int32)


# --- policies -------------------------------------------------------------------------------


def check_policy(model: Model, policy: jax.Array, what: str = "policy") -> jax.Array:
    """Validate a policy: ``[S]`` integer actions or ``[S, A]`` probabilities (rows sum to 1).

    Shapes are always checked; values only when concrete (not under ``jit``/``vmap``).
    """
    S, A = model.num_states, model.num_actions
    policy = jnp.asarray(policy)
    if jnp.issubdtype(policy.dtype, jnp.integer):
        if policy.shape != (S,):
            raise ValueError(
                f"{what}: an integer (deterministic) policy must have shape [S]={(S,)}, "
                f"got {policy.shape}"
            )
        if is_concrete(policy):
            p = np.asarray(policy)
            if (p < 0).any() or (p >= A).any():
                raise ValueError(
                    f"{what}: actions must be in [0, {A}), got min {p.min()} max {p.max()}"
                )
        return policy
    if jnp.issubdtype(policy.dtype, jnp.floating):
        if policy.shape != (S, A):
            hint = " (integer actions need an int dtype)" if policy.shape == (S,) else ""
            raise ValueError(
                f"{what}: a stochastic policy must have shape [S, A]={(S, A)}, got "
                f"{policy.shape}{hint}"
            )
        if is_concrete(policy):
            check_policy_rows(what, policy)
        return policy
    raise ValueError(
        f"{what}: dtype must be integer ([S] actions) or float ([S, A]), got {policy.dtype}"
    )


def uniform_policy(model: Model) -> jax.Array:
    """The uniform random policy ``[S, A]``."""
    S, A = model.num_states, model.num_actions
    return jnp.full((S, A), 1.0 / A, model.gamma.dtype)


class DenseChain(NamedTuple):
    P: jax.Array  # [S, S] transition matrix of the chain


class SparseChain(NamedTuple):
    next_states: jax.Array  # [S, M] successor indices
    probs: jax.Array  # [S, M] their probabilities


Chain = DenseChain | SparseChain


def policy_chain(
    model: Model, policy: jax.Array, r: jax.Array | None = None
) -> tuple[Chain, jax.Array]:
    """The Markov chain a policy induces: ``(P_pi, r_pi [S])``.

    ``P_pi[s, s'] = sum_a pi(a|s) P[s, a, s']``, ``r_pi[s] = sum_a pi(a|s) r[s, a]``. Dense
    models give a :class:`DenseChain` ``[S, S]``; sparse ones a :class:`SparseChain` with
    ``M = K`` successors (deterministic policy) or ``M = A K`` (stochastic). Pass the expected
    reward ``r [S, A]`` when it is at hand (inside loops: it reads all of ``P`` and ``R``).
    """
    r = model.expected_reward() if r is None else r
    S = model.num_states
    rows = jnp.arange(S)
    deterministic = jnp.issubdtype(policy.dtype, jnp.integer)
    if deterministic:
        r_pi = r[rows, policy]
    else:
        policy = policy.astype(r.dtype)
        r_pi = jnp.sum(policy * r, axis=-1)
    if isinstance(model, TabularMDP):
        if deterministic:
            return DenseChain(model.P[rows, policy]), r_pi
        return DenseChain(jnp.einsum("sa,sat->st", policy, model.P, precision=HIGHEST)), r_pi
    if deterministic:
        return SparseChain(model.next_states[rows, policy], model.probs[rows, policy]), r_pi
    probs = policy[:, :, None] * model.probs
    return SparseChain(model.next_states.reshape(S, -1), probs.reshape(S, -1)), r_pi


def chain_apply(chain: Chain, v: jax.Array) -> jax.Array:
    """``P_pi v`` -> ``[S]``."""
    if isinstance(chain, DenseChain):
        return jnp.matmul(chain.P, v, precision=HIGHEST)
    return jnp.sum(chain.probs * v[chain.next_states], axis=-1)


def chain_matrix(chain: Chain) -> jax.Array:
    """The dense ``[S, S]`` matrix of a chain (``O(S^2)`` memory for sparse ones)."""
    if isinstance(chain, DenseChain):
        return chain.P
    S = chain.next_states.shape[0]
    rows = jnp.broadcast_to(jnp.arange(S)[:, None], chain.next_states.shape)
    return jnp.zeros((S, S), chain.probs.dtype).at[rows, chain.next_states].add(chain.probs)


def _check_values(model: Model, v: jax.Array, what: str = "v") -> None:
    if jnp.shape(v) != (model.num_states,):
        raise ValueError(f"{what} must have shape [S]={(model.num_states,)}, got {jnp.shape(v)}")


__all__ = [
    "Chain",
    "DenseChain",
    "Model",
    "SparseChain",
    "chain_apply",
    "chain_matrix",
    "check_model",
    "check_policy",
    "default_tie_tol",
    "expected_next",
    "greedy_policy",
    "mask_terminal",
    "policy_chain",
    "q_from",
    "q_values",
    "uniform_policy",
]
