"""Optimal control by dynamic programming: value, policy and modified policy iteration.

All three run the loop of :mod:`jaxrl.dp.gpi` (generalized policy iteration):

    v_0 given;  repeat:  q = backup(v);  u = max_a q;  pi = greedy(q);  v = evaluate(pi, u)

with ``evaluate(pi, u) = u`` (value iteration), ``T_pi^{m-1} u`` (modified policy iteration,
Puterman 1994 section 6.5) or ``v_pi`` (policy iteration, Howard 1960). Each returns a
:class:`DPResult`; ``iterations`` counts Bellman optimality backups ``q = backup(v)``, and
``evaluation_sweeps`` the expectation sweeps of the evaluation steps. The stop rules
(``stop="norm" | "span" | "none"``) and the ``stop="span"`` epsilon-optimality certificate are
described in :mod:`jaxrl.dp.gpi`.

Policy iteration also stops when the policy is stable or its values stop improving (so it
terminates when two policies are equally good); its improvement step keeps the current action
unless another one is better by more than the tie tolerance.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from envs.tabular import TabularMDP
from jaxrl.config import check_choice, check_positive_int
from jaxrl.dp.backup import (
    Model,
    chain_apply,
    check_model,
    mask_terminal,
    policy_chain,
    uniform_policy,
)
from jaxrl.dp.evaluation import iterate_chain, solve_chain
from jaxrl.dp.gpi import DPResult, check_solver, gpi
from jaxrl.dp.memory import check_model_memory
from jaxrl.dp.stopping import check_loop_args

UNROLL = 1  # value iteration's default backups per loop-condition check


# --- value iteration ------------------------------------------------------------------------


def _plain_update(pi, u, v_prev, aux, i):
    return u, aux, 0


@partial(jax.jit, static_argnames=("max_iters", "stop", "unroll"))
def _value_iteration(model, v0, tol, max_iters, stop, unroll):
    r = model.expected_reward()
    return gpi(model, r, v0, _plain_update, tol, max_iters, stop, False, unroll)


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
    v0 = check_solver(model, v0, tol, max_iters, stop, unroll, "value_iteration")
    return _value_iteration(model, v0, tol, max_iters, stop, unroll)


# --- modified policy iteration --------------------------------------------------------------


def _partial_evaluation(model: Model, r: jax.Array, m: int):
    """``evaluate(pi, u) = T_pi^{m-1} u``."""

    def evaluate(pi, u, v_prev, aux, i):
        chain, r_pi = policy_chain(model, pi, r)

        def sweep(_, v):
            return mask_terminal(model, r_pi + model.gamma * chain_apply(chain, v))

        return jax.lax.fori_loop(0, m - 1, sweep, u), aux, m - 1

    return evaluate


@partial(jax.jit, static_argnames=("m", "max_iters", "stop", "unroll"))
def _modified_policy_iteration(model, v0, m, tol, max_iters, stop, unroll):
    r = model.expected_reward()
    evaluate = _partial_evaluation(model, r, m)
    return gpi(model, r, v0, evaluate, tol, max_iters, stop, False, unroll)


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
    v0 = check_solver(model, v0, tol, max_iters, stop, unroll, "modified_policy_iteration")
    return _modified_policy_iteration(model, v0, m, tol, max_iters, stop, unroll)


# --- policy iteration -----------------------------------------------------------------------


@partial(jax.jit, static_argnames=("evaluation", "max_iters", "eval_max_iters"))
def _policy_iteration(model, tol, max_iters, evaluation, eval_max_iters):
    r = model.expected_reward()

    def exact(pi, u, v_prev, aux=None, i=None):
        chain, r_pi = policy_chain(model, pi, r)
        return solve_chain(chain, r_pi, model.gamma, model.terminal), aux, 0

    def iterative(pi, u, v_prev, aux=None, i=None):  # warm-started from the previous values
        chain, r_pi = policy_chain(model, pi, r)
        res = iterate_chain(chain, r_pi, model.gamma, model.terminal, v_prev, tol, eval_max_iters)
        return res.values, aux, res.iterations

    evaluate = exact if evaluation == "exact" else iterative
    v0, _, sweeps0 = evaluate(uniform_policy(model), None, jnp.zeros(model.num_states, r.dtype))
    res = gpi(model, r, v0, evaluate, tol, max_iters, "norm", keep_policy=True)
    return res._replace(evaluation_sweeps=res.evaluation_sweeps + sweeps0)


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
    check_model_memory(model, "policy_iteration", evaluation=evaluation)
    return _policy_iteration(model, tol, max_iters, evaluation, eval_max_iters)


__all__ = [
    "DPResult",
    "modified_policy_iteration",
    "policy_iteration",
    "value_iteration",
]
