"""Optimal control by dynamic programming: value, policy and modified policy iteration.

All three are one loop (generalized policy iteration, Sutton & Barto 2018 section 4.6):

    v_0 given;  repeat:  q = backup(v);  u = max_a q;  pi = greedy(q);  v = evaluate(pi, u)

with ``evaluate(pi, u) = u`` (value iteration), ``T_pi^{m-1} u`` (modified policy iteration,
Puterman 1994 section 6.5) or ``v_pi`` (policy iteration, Howard 1960). Each returns a
:class:`DPResult`; ``iterations`` counts Bellman optimality backups ``q = backup(v)``.

Stopping (``stop=``):

* ``"norm"`` (default) -- ``delta = max_s |u(s) - v(s)| < tol`` (plus the float precision floor
  of :mod:`jaxrl.dp.stopping`).
* ``"span"`` -- ``error_bound < tol`` with ``error_bound = gamma / (1 - gamma) * span(u - v)``,
  ``span(x) = max x - min x``. Then the greedy policy is ``tol``-optimal:
  ``v* - v_pi <= error_bound`` everywhere (MacQueen's bounds; Puterman Thm 6.6.6), because for
  any ``v`` and ``pi`` greedy w.r.t. it, ``Tv + gamma/(1-gamma) min(Tv - v) <= v_pi <= v* <=
  Tv + gamma/(1-gamma) max(Tv - v)``. Needs ``gamma < 1``. It stops earlier than ``"norm"``
  (a constant offset in ``u - v`` costs nothing) when only the policy matters.
* ``"none"`` -- exactly ``max_iters`` iterations (benchmarks).

Policy iteration also stops when the policy is stable or its values stop improving (so it
terminates when two policies are equally good); its improvement step keeps the current action
unless another one is better by more than the tie tolerance.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from envs.tabular import TabularMDP
from jaxrl.config import check_choice, check_positive_int, is_concrete
from jaxrl.dp.backup import (
    Model,
    chain_apply,
    check_model,
    default_tie_tol,
    greedy_policy,
    mask_terminal,
    policy_chain,
    q_from,
    uniform_policy,
)
from jaxrl.dp.evaluation import initial_values, iterate_chain, solve_chain
from jaxrl.dp.stopping import (
    STALL_ULPS,
    check_loop_args,
    check_stop,
    init_stop_state,
    resolution,
    unrolled_while,
)

STOPS = ("norm", "span", "none")
UNROLL = 1  # value iteration's default backups per loop-condition check


class DPResult(NamedTuple):
    """Result of a DP solver (batched: every field gains a leading ``[B]``)."""

    values: jax.Array  # [S] u = max_a q, the latest value iterate
    q: jax.Array  # [S, A] backup of the values before the last update
    policy: jax.Array  # [S] int32 greedy w.r.t. q (lowest index among ties)
    iterations: jax.Array  # [] int32 Bellman optimality backups done
    delta: jax.Array  # [] max_s |u(s) - v(s)| of the last backup
    converged: jax.Array  # [] bool: stop criterion met (see module docstring)
    error_bound: jax.Array  # [] gamma/(1-gamma) span(u - v) >= max_s v*(s) - v_policy(s)


class _Carry(NamedTuple):
    v: jax.Array  # [S] values that were backed up
    q: jax.Array  # [S, A]
    u: jax.Array  # [S] max_a q
    pi: jax.Array  # [S] policy the next evaluation uses
    i: jax.Array  # [] backups done
    delta: jax.Array
    bound: jax.Array
    done: jax.Array
    converged: jax.Array
    stop: object  # StopState


def _error_bound(gamma, diff):
    span = jnp.max(diff) - jnp.min(diff)
    factor = jnp.where(gamma < 1, gamma / jnp.where(gamma < 1, 1 - gamma, 1.0), jnp.inf)
    return jnp.where(span > 0, factor * span, jnp.zeros((), diff.dtype))


def _gpi(
    model: Model,
    r: jax.Array,
    v0: jax.Array,
    evaluate: Callable[[jax.Array, jax.Array, jax.Array], jax.Array],
    tol,
    max_iters: int,
    stop: str,
    keep_policy: bool,
    unroll: int = 1,
) -> DPResult:
    """The shared loop. ``r [S, A]`` is the expected reward; ``evaluate(pi, u, v_prev) -> v`` the
    partial or complete evaluation of ``pi`` (``u = T v_prev``)."""
    gamma = model.gamma

    def backup(v, pi_prev, stop_state, flat):
        """One optimality backup and the stop test; ``flat``: evaluated values stopped improving."""
        q = q_from(model, r, v)
        u = jnp.max(q, axis=-1)
        diff = u - mask_terminal(model, v)
        delta = jnp.max(jnp.abs(diff))
        bound = _error_bound(gamma, diff)
        greedy = greedy_policy(q)
        if pi_prev is not None:  # switch only to a strictly (beyond tie tolerance) better action
            rows = jnp.arange(q.shape[0])
            keep = q[rows, pi_prev] >= u - default_tie_tol(q)
            pi = jnp.where(keep, pi_prev, greedy)
            stable = jnp.all(pi == pi_prev)
        else:
            pi, stable = greedy, jnp.zeros((), bool)
        at_floor, stalled, stop_state = check_stop(delta, u, stop_state)
        hit = {"norm": delta < tol, "span": bound < tol, "none": jnp.zeros((), bool)}[stop]
        finite = jnp.all(jnp.isfinite(u))  # e.g. an improper policy's solve at gamma = 1
        converged = (hit | stable | flat | (at_floor & (stop == "norm"))) & finite
        done = converged | at_floor | stalled | ~finite
        if stop == "none":
            done = jnp.zeros((), bool)
        return q, u, pi, delta, bound, done, converged, stop_state

    def body(c: _Carry) -> _Carry:
        v = evaluate(c.pi, c.u, c.v)
        flat = jnp.zeros((), bool)
        if keep_policy:  # policy iteration: values are monotone, so no gain means done
            flat = jnp.max(v - c.v) <= STALL_ULPS * resolution(v)
        pi_prev = c.pi if keep_policy else None
        q, u, pi, delta, bound, done, conv, stop_state = backup(v, pi_prev, c.stop, flat)
        return _Carry(v, q, u, pi, c.i + 1, delta, bound, done, conv, stop_state)

    def cond(c: _Carry):
        return (c.i < max_iters) & ~c.done

    no = jnp.zeros((), bool)  # the first backup has no previous policy to keep
    q, u, pi, delta, bound, done, conv, stop_state = backup(v0, None, init_stop_state(v0.dtype), no)
    init = _Carry(v0, q, u, pi, jnp.ones((), jnp.int32), delta, bound, done, conv, stop_state)
    c = unrolled_while(cond, body, init, unroll)
    return DPResult(
        values=c.u,
        q=c.q,
        policy=greedy_policy(c.q),
        iterations=c.i,
        delta=c.delta,
        converged=c.converged,
        error_bound=c.bound,
    )


def _check_common(model: Model, tol, max_iters: int, stop: str) -> None:
    check_model(model)
    check_loop_args(tol, max_iters)
    check_choice("stop", stop, STOPS)
    if stop == "span" and is_concrete(model.gamma) and float(model.gamma) >= 1.0:
        raise ValueError(
            "stop='span' bounds the error by gamma/(1-gamma) span(Tv - v), which needs gamma < 1; "
            "use stop='norm' for undiscounted problems"
        )


# --- value iteration ------------------------------------------------------------------------


@partial(jax.jit, static_argnames=("max_iters", "stop", "unroll"))
def _value_iteration(model, v0, tol, max_iters, stop, unroll):
    r = model.expected_reward()
    return _gpi(model, r, v0, lambda pi, u, v: u, tol, max_iters, stop, False, unroll)


def value_iteration(
    model: Model,
    tol: float = 1e-8,
    max_iters: int = 100_000,
    stop: str = "norm",
    v0: jax.Array | None = None,
    unroll: int = UNROLL,
) -> DPResult:
    """Value iteration ``v <- max_a [r + gamma P v]`` (Sutton & Barto 2018, section 4.4).

    Args:
      model: dense :class:`TabularMDP` or :class:`SparseMDP` (one MDP; ``jax.vmap`` batches).
      tol: stopping tolerance (``stop="norm"``: on ``max|v_{k+1} - v_k|``; ``"span"``: on the
        bound on ``v* - v_policy``).
      max_iters: backup limit (Python int).
      stop: ``"norm"``, ``"span"`` or ``"none"`` (see the module docstring).
      v0: initial values ``[S]`` (default 0).
      unroll: backups per loop-condition check (results do not depend on it; see
        :func:`jaxrl.dp.stopping.unrolled_while`).

    Returns:
      :class:`DPResult`; ``policy`` is greedy w.r.t. the last backed-up values, so
      ``error_bound`` bounds its suboptimality.
    """
    _check_common(model, tol, max_iters, stop)
    check_positive_int("unroll", unroll)
    return _value_iteration(model, initial_values(model, v0), tol, max_iters, stop, unroll)


# --- modified policy iteration --------------------------------------------------------------


def _partial_evaluation(model: Model, r: jax.Array, m: int):
    """``evaluate(pi, u) = T_pi^{m-1} u``."""

    def evaluate(pi, u, v_prev):
        chain, r_pi = policy_chain(model, pi, r)

        def sweep(_, v):
            return mask_terminal(model, r_pi + model.gamma * chain_apply(chain, v))

        return jax.lax.fori_loop(0, m - 1, sweep, u)

    return evaluate


@partial(jax.jit, static_argnames=("m", "max_iters", "stop", "unroll"))
def _modified_policy_iteration(model, v0, m, tol, max_iters, stop, unroll):
    r = model.expected_reward()
    evaluate = _partial_evaluation(model, r, m)
    return _gpi(model, r, v0, evaluate, tol, max_iters, stop, False, unroll)


def modified_policy_iteration(
    model: Model,
    m: int = 16,
    tol: float = 1e-8,
    max_iters: int = 100_000,
    stop: str = "norm",
    v0: jax.Array | None = None,
    unroll: int = 1,
) -> DPResult:
    """Modified policy iteration (Puterman & Shin 1978; Puterman 1994, section 6.5).

    Each iteration does one optimality backup ``u = T v`` (greedy ``pi``) and then ``m - 1``
    expectation backups ``v = T_pi^{m-1} u``, which read only ``P[s, pi(s), :]`` -- ``A`` times
    cheaper than an optimality backup. ``m = 1`` is value iteration; ``m -> inf`` is policy
    iteration. Converges in far fewer optimality backups than value iteration when ``gamma``
    is close to 1. Arguments and result as in :func:`value_iteration`.
    """
    check_positive_int("m", m)
    check_positive_int("unroll", unroll)
    _check_common(model, tol, max_iters, stop)
    v0 = initial_values(model, v0)
    return _modified_policy_iteration(model, v0, m, tol, max_iters, stop, unroll)


# --- policy iteration -----------------------------------------------------------------------


@partial(jax.jit, static_argnames=("evaluation", "max_iters", "eval_max_iters"))
def _policy_iteration(model, tol, max_iters, evaluation, eval_max_iters):
    r = model.expected_reward()

    def exact(pi, u, v_prev):
        chain, r_pi = policy_chain(model, pi, r)
        return solve_chain(chain, r_pi, model.gamma, model.terminal)

    def iterative(pi, u, v_prev):  # warm-started from the previous values
        chain, r_pi = policy_chain(model, pi, r)
        res = iterate_chain(chain, r_pi, model.gamma, model.terminal, v_prev, tol, eval_max_iters)
        return res.values

    evaluate = exact if evaluation == "exact" else iterative
    v0 = evaluate(uniform_policy(model), None, jnp.zeros(model.num_states, model.gamma.dtype))
    return _gpi(model, r, v0, evaluate, tol, max_iters, "norm", keep_policy=True)


def policy_iteration(
    model: Model,
    tol: float = 1e-8,
    max_iters: int = 1_000,
    evaluation: str | None = None,
    eval_max_iters: int = 100_000,
) -> DPResult:
    """Policy iteration (Howard 1960; Sutton & Barto 2018, section 4.3).

    Starts from the uniform random policy (proper on episodic problems, so ``gamma = 1`` works),
    then alternates greedy improvement and evaluation. Stops when the policy is stable, or when
    ``max|T v_pi - v_pi| < tol`` (values no longer improve; also at the float precision floor).

    Args:
      evaluation: ``"exact"`` (linear solve, ``O(S^3)``; default for dense models) or
        ``"iterative"`` (to ``tol``, warm-started; default for sparse models).
      eval_max_iters: sweep limit of each iterative evaluation.
    """
    check_model(model)
    check_loop_args(tol, max_iters)
    check_positive_int("eval_max_iters", eval_max_iters)
    if evaluation is None:
        evaluation = "exact" if isinstance(model, TabularMDP) else "iterative"
    check_choice("evaluation", evaluation, ("exact", "iterative"))
    return _policy_iteration(model, tol, max_iters, evaluation, eval_max_iters)


__all__ = [
    "DPResult",
    "modified_policy_iteration",
    "policy_iteration",
    "value_iteration",
]
