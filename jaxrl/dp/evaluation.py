"""Policy evaluation: iterative (Bellman expectation backups) and exact (a linear solve).

``v_pi`` solves ``v = r_pi + gamma P_pi v`` (Sutton & Barto 2018, eq. 4.4-4.5; the iterative
form is their section 4.1, synchronous version). Terminal states have value 0; with
``gamma = 1`` the exact solve is restricted to non-terminal states, which is non-singular
whenever the policy reaches a terminal state with probability 1 from everywhere (a *proper*
policy). For an improper policy at ``gamma = 1`` values diverge: the iterative form reports
``converged=False`` and the solve returns non-finite values.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl.config import check_choice, check_range, is_concrete
from jaxrl.dp.backup import (
    Chain,
    DenseChain,
    Model,
    chain_apply,
    chain_matrix,
    check_model,
    check_policy,
    policy_chain,
)
from jaxrl.dp.stopping import check_loop_args, check_stop, init_stop_state

HIGHEST = jax.lax.Precision.HIGHEST


class EvaluationResult(NamedTuple):
    """Result of iterative evaluation (batched: every field gains a leading ``[B]``)."""

    values: jax.Array  # [S] v_pi
    iterations: jax.Array  # [] int32 sweeps done
    delta: jax.Array  # [] max |v_k - v_{k-1}| of the last sweep
    converged: jax.Array  # [] bool: delta < tol, or at the dtype's precision floor


def iterate_chain(
    chain: Chain,
    r: jax.Array,
    gamma: jax.Array,
    terminal: jax.Array,
    v0: jax.Array,
    tol,
    max_iters: int,
) -> EvaluationResult:
    """Iterate ``v <- r + gamma P v`` (terminal values 0) until ``delta < tol``."""
    zero = jnp.zeros((), r.dtype)

    def sweep(v):
        return jnp.where(terminal, zero, r + gamma * chain_apply(chain, v))

    def cond(c):
        v, i, delta, done, conv, stop = c
        return (i < max_iters) & ~done

    def body(c):
        v, i, _, _, _, stop = c
        v_new = sweep(v)
        delta = jnp.max(jnp.abs(v_new - v))
        at_floor, stalled, stop = check_stop(delta, v_new, stop)
        finite = jnp.isfinite(delta)
        conv = ((delta < tol) | at_floor) & finite
        return v_new, i + 1, delta, conv | stalled | ~finite, conv, stop

    v0 = jnp.where(terminal, zero, v0.astype(r.dtype))
    init = (v0, jnp.zeros((), jnp.int32), jnp.asarray(jnp.inf, r.dtype), False, False)
    v, i, delta, _, conv, _ = jax.lax.while_loop(cond, body, init + (init_stop_state(r.dtype),))
    return EvaluationResult(v, i, delta, conv)


def solve_chain(chain: Chain, r: jax.Array, gamma: jax.Array, terminal: jax.Array) -> jax.Array:
    """Solve ``(I - gamma P) v = r`` on non-terminal states, ``v = 0`` on terminal ones."""
    P = chain_matrix(chain)
    S = P.shape[0]
    eye = jnp.eye(S, dtype=P.dtype)
    A = eye - gamma * jnp.where(terminal[None, :], 0.0, P)
    A = jnp.where(terminal[:, None], eye, A)
    b = jnp.where(terminal, 0.0, r)
    return jnp.linalg.solve(A, b)


@partial(jax.jit, static_argnames=("max_iters",))
def _policy_evaluation(model, policy, v0, tol, max_iters):
    chain, r_pi = policy_chain(model, policy)
    return iterate_chain(chain, r_pi, model.gamma, model.terminal, v0, tol, max_iters)


def policy_evaluation(
    model: Model,
    policy: jax.Array,
    tol: float = 1e-8,
    max_iters: int = 100_000,
    v0: jax.Array | None = None,
) -> EvaluationResult:
    """Iterative policy evaluation (synchronous Bellman expectation backups).

    Args:
      model: a dense :class:`TabularMDP` or a :class:`SparseMDP` (one MDP; ``vmap`` for batches).
      policy: ``[S]`` integer actions or ``[S, A]`` action probabilities.
      tol: stop when ``max_s |v_k - v_{k-1}| < tol`` (or at the float precision floor, see
        :mod:`jaxrl.dp.stopping`).
      max_iters: sweep limit (a Python int).
      v0: initial values ``[S]`` (default 0).

    Returns:
      :class:`EvaluationResult` with ``values [S]``, ``iterations``, ``delta``, ``converged``.
    """
    check_model(model)
    policy = check_policy(model, policy)
    check_loop_args(tol, max_iters)
    v0 = initial_values(model, v0)
    return _policy_evaluation(model, policy, v0, tol, max_iters)


@jax.jit
def _policy_evaluation_exact(model, policy):
    chain, r_pi = policy_chain(model, policy)
    return solve_chain(chain, r_pi, model.gamma, model.terminal)


def policy_evaluation_exact(model: Model, policy: jax.Array) -> jax.Array:
    """``v_pi`` by a linear solve of ``(I - gamma P_pi) v = r_pi`` -> ``[S]``.

    ``O(S^3)`` time and ``O(S^2)`` memory (a sparse model's chain is densified). With
    ``gamma = 1`` the solve is restricted to non-terminal states (terminal values are 0), which
    is non-singular for proper policies.
    """
    check_model(model)
    policy = check_policy(model, policy)
    return _policy_evaluation_exact(model, policy)


@partial(jax.jit, static_argnames=("method", "max_iters"))
def _markov_chain_values(P, r, gamma, terminal, method, tol, max_iters):
    chain = DenseChain(P)
    if method == "solve":
        return solve_chain(chain, r, gamma, terminal)
    v0 = jnp.zeros_like(r)
    return iterate_chain(chain, r, gamma, terminal, v0, tol, max_iters).values


def markov_chain_values(
    P: jax.Array,
    r: jax.Array,
    gamma: float | jax.Array,
    method: str = "solve",
    terminal: jax.Array | None = None,
    tol: float = 1e-8,
    max_iters: int = 100_000,
) -> jax.Array:
    """Values ``v = r + gamma P v`` of a Markov reward process -> ``[S]``.

    Args:
      P: ``[S, S]`` transition matrix (rows sum to 1).
      r: ``[S]`` expected reward on leaving each state.
      gamma: discount in ``[0, 1]``.
      method: ``"solve"`` (linear solve) or ``"iterate"`` (fixed-point iteration to ``tol``).
      terminal: optional ``[S]`` bool; terminal states have value 0 and are excluded from the
        solve (needed for ``gamma = 1``).
    """
    check_choice("method", method, ("solve", "iterate"))
    P = jnp.asarray(P)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"markov_chain_values: P must be [S, S], got shape {P.shape}")
    S = P.shape[0]
    if not jnp.issubdtype(P.dtype, jnp.floating):
        P = P.astype(jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    r = jnp.asarray(r, P.dtype)
    if r.shape != (S,):
        raise ValueError(f"markov_chain_values: r must have shape [S]={(S,)}, got {r.shape}")
    check_range("gamma", gamma, 0.0, 1.0)
    check_loop_args(tol, max_iters)
    if is_concrete(P):
        p = np.asarray(P, np.float64)
        sums = p.sum(-1)
        if (p < 0).any() or (np.abs(sums - 1.0) > 1e-5).any():
            raise ValueError("markov_chain_values: P must be non-negative with rows summing to 1")
    terminal = jnp.zeros(S, bool) if terminal is None else jnp.asarray(terminal, bool)
    if terminal.shape != (S,):
        raise ValueError(
            f"markov_chain_values: terminal must have shape {(S,)}, got {terminal.shape}"
        )
    gamma = jnp.asarray(gamma, P.dtype)
    return _markov_chain_values(P, r, gamma, terminal, method, tol, max_iters)


def initial_values(model: Model, v0) -> jax.Array:
    """``v0`` checked and cast to the model's dtype (zeros when ``None``)."""
    dtype = model.gamma.dtype
    if v0 is None:
        return jnp.zeros(model.num_states, dtype)
    v0 = jnp.asarray(v0, dtype)
    if v0.shape != (model.num_states,):
        raise ValueError(f"v0 must have shape [S]={(model.num_states,)}, got {v0.shape}")
    return v0


__all__ = [
    "EvaluationResult",
    "iterate_chain",
    "markov_chain_values",
    "policy_evaluation",
    "policy_evaluation_exact",
    "solve_chain",
]
