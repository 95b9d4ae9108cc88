"""Accelerated value iteration: anchored (Halpern) and Anderson-accelerated.

Both run the loop of :mod:`jaxrl.dp.gpi` (one optimality backup ``u = T v`` per iteration, same
:class:`~jaxrl.dp.gpi.DPResult`, same stop rules and ``stop="span"`` certificate) and change only
the next iterate:

* **Anchored VI** (Lee & Ryu 2023, "Accelerating Value Iteration with Anchoring", NeurIPS;
  Halpern 1967): ``v_k = beta_k v_0 + (1 - beta_k) T v_{k-1}`` with
  ``beta_k = 1 / sum_{i=0}^k gamma^{-2i}`` (``1 / (k + 1)`` at ``gamma = 1``). Its Bellman
  error decays as ``O(1/k)`` even at ``gamma = 1``, where plain VI can stall; for
  ``k >> 1 / (1 - gamma)`` the anchor weight vanishes and it becomes plain VI.
* **Anderson VI** (Geist & Scherrer 2018, "Anderson Acceleration for Reinforcement Learning",
  EWRL; Anderson 1965; type-II, mixing 1): keep the last ``m + 1`` pairs ``(v_i, T v_i)``;
  with residuals ``f_i = T v_i - v_i`` (centred, ``f_i - mean(f_i)``, under ``stop="span"``,
  whose certificate ignores constant offsets), solve ``min ||sum_i alpha_i f_i||_2`` subject to
  ``sum_i alpha_i = 1`` (Tikhonov-regularised normal equations) and take
  ``v = sum_i alpha_i T v_i``. *Safeguard*: when an extrapolated point's residual (the
  quantity the stop rule watches: span for ``stop="span"``, sup-norm otherwise) exceeds the
  last accepted one, it is rejected, the memory is cleared and the plain step ``T v_acc`` from
  the last accepted point is taken instead (always accepted). Plain VI steps never increase
  either residual, so the safeguarded iteration keeps VI's convergence guarantee; a rejection
  costs one extra backup, counted in ``iterations``.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl.config import check_positive_int, check_range
from jaxrl.dp.backup import HIGHEST, Model, mask_terminal
from jaxrl.dp.gpi import DPResult, check_solver, gpi, span


def anchor_weight(gamma: jax.Array, k: jax.Array) -> jax.Array:
    """``beta_k = 1 / sum_{i=0}^k gamma^{-2i} = gamma^{2k} (1 - gamma^2) / (1 - gamma^{2k+2})``.

    The closed form avoids the overflow of ``gamma^{-2i}``; ``1 / (k + 1)`` at ``gamma = 1``.
    """
    k = jnp.asarray(k, gamma.dtype)
    g2 = gamma * gamma
    below = gamma < 1
    num = jnp.power(g2, k) * (1 - g2)
    den = 1 - jnp.power(g2, k + 1)
    beta = num / jnp.where(below, den, 1.0)
    return jnp.where(below, beta, 1.0 / (k + 1))


@partial(jax.jit, static_argnames=("max_iters", "stop", "unroll"))
def _anchored_value_iteration(model, v0, tol, max_iters, stop, unroll):
    r = model.expected_reward()
    anchor = mask_terminal(model, v0)

    def update(pi, u, v_prev, aux, i):
        beta = anchor_weight(model.gamma, i)
        return beta * anchor + (1 - beta) * u, aux, 0

    return gpi(model, r, v0, update, tol, max_iters, stop, False, unroll)


def anchored_value_iteration(
    model: Model,
    tol: float = 1e-8,
    max_iters: int = 100_000,
    stop: str = "norm",
    v0: jax.Array | None = None,
    unroll: int = 1,
) -> DPResult:
    """Anchored (Halpern) value iteration, Lee & Ryu (2023) Anc-VI; the anchor is ``v0``.

    Arguments and result as in :func:`jaxrl.dp.value_iteration`.
    """
    v0 = check_solver(model, v0, tol, max_iters, stop, unroll, "anchored_value_iteration")
    return _anchored_value_iteration(model, v0, tol, max_iters, stop, unroll)


class AndersonState(NamedTuple):
    """Memory of :func:`anderson_value_iteration` (``M = memory + 1`` slots, a ring buffer)."""

    v: jax.Array  # [M, S] accepted iterates
    tv: jax.Array  # [M, S] their backups T v
    filled: jax.Array  # [M] bool slot holds a pair
    slot: jax.Array  # [] int32 next slot to write
    u_acc: jax.Array  # [S] T v of the last accepted iterate (the fallback step)
    res_acc: jax.Array  # [] residual of the last accepted iterate
    forced: jax.Array  # [] bool the current iterate is a fallback step (accept it)
    rejected: jax.Array  # [] int32 extrapolations rejected so far


def anderson_weights(f: jax.Array, filled: jax.Array, reg) -> jax.Array:
    """``alpha [M]``: ``argmin ||alpha^T f||_2`` s.t. ``sum alpha = 1`` over filled rows.

    ``f [M, S]`` residuals. Normal equations ``(F F^T + reg tr I) x = 1``, ``alpha = x / sum x``;
    empty slots get weight 0.
    """
    f = jnp.where(filled[:, None], f, 0.0)
    gram = jnp.matmul(f, f.T, precision=HIGHEST)  # [M, M]
    M = gram.shape[0]
    both = filled[:, None] & filled[None, :]
    scale = jnp.trace(gram) / jnp.maximum(jnp.sum(filled), 1) + jnp.finfo(f.dtype).tiny
    eye = jnp.eye(M, dtype=f.dtype)
    gram = jnp.where(both, gram, 0.0) + reg * scale * eye + jnp.where(filled, 0.0, 1.0) * eye
    x = jnp.linalg.solve(gram, filled.astype(f.dtype))
    return x / jnp.sum(x)


def _anderson_update(model: Model, stop: str, reg):
    def residual(diff):
        return span(diff) if stop == "span" else jnp.max(jnp.abs(diff))

    def update(pi, u, v_prev, st: AndersonState, i):
        res = residual(u - mask_terminal(model, v_prev))
        accept = st.forced | (res <= st.res_acc)
        # accepted: remember (v_prev, u) and extrapolate
        v_mem = st.v.at[st.slot].set(v_prev)
        tv_mem = st.tv.at[st.slot].set(u)
        filled = st.filled.at[st.slot].set(True)
        f = tv_mem - v_mem
        if stop == "span":  # the certificate ignores constant offsets: minimise the span part
            f = f - jnp.mean(f, axis=-1, keepdims=True)
        alpha = anderson_weights(f, filled, reg)
        v_aa = mask_terminal(model, jnp.matmul(alpha, tv_mem, precision=HIGHEST))
        v_aa = jnp.where(jnp.all(jnp.isfinite(v_aa)), v_aa, u)
        M = st.v.shape[0]
        ok = AndersonState(v_mem, tv_mem, filled, (st.slot + 1) % M, u, res, jnp.zeros((), bool),
                           st.rejected)  # fmt: skip
        # rejected: clear the memory, take the plain step from the last accepted point
        bad = AndersonState(st.v, st.tv, jnp.zeros_like(st.filled), jnp.zeros((), jnp.int32),
                            st.u_acc, st.res_acc, jnp.ones((), bool), st.rejected + 1)  # fmt: skip
        new = jax.tree.map(lambda a, b: jnp.where(accept, a, b), ok, bad)
        return jnp.where(accept, v_aa, st.u_acc), new, 0

    return update


@partial(jax.jit, static_argnames=("memory", "max_iters", "stop", "unroll"))
def _anderson_value_iteration(model, v0, memory, reg, tol, max_iters, stop, unroll):
    r = model.expected_reward()
    S, dtype = model.num_states, v0.dtype
    M = memory + 1
    st = AndersonState(
        v=jnp.zeros((M, S), dtype),
        tv=jnp.zeros((M, S), dtype),
        filled=jnp.zeros((M,), bool),
        slot=jnp.zeros((), jnp.int32),
        u_acc=jnp.zeros((S,), dtype),
        res_acc=jnp.asarray(jnp.inf, dtype),
        forced=jnp.ones((), bool),
        rejected=jnp.zeros((), jnp.int32),
    )
    update = _anderson_update(model, stop, reg)
    return gpi(model, r, v0, update, tol, max_iters, stop, False, unroll, aux0=st)


def anderson_value_iteration(
    model: Model,
    memory: int = 5,
    tol: float = 1e-8,
    max_iters: int = 100_000,
    stop: str = "norm",
    v0: jax.Array | None = None,
    regularization: float = 1e-10,
    unroll: int = 1,
) -> DPResult:
    """Safeguarded Anderson-accelerated value iteration (Geist & Scherrer 2018).

    Args:
      memory: number ``m`` of past residual differences (``m + 1`` stored pairs, ``[m+1, S]``
        twice: ``2 (m + 1) S`` floats of extra memory).
      regularization: Tikhonov weight, relative to the mean squared residual norm.
      Others as in :func:`jaxrl.dp.value_iteration`. ``iterations`` includes the backups of
      rejected extrapolations.
    """
    check_positive_int("memory", memory)
    check_range("regularization", regularization, 0.0)
    name = "anderson_value_iteration"
    v0 = check_solver(model, v0, tol, max_iters, stop, unroll, name, memory=memory)
    reg = jnp.asarray(regularization, v0.dtype)
    return _anderson_value_iteration(model, v0, memory, reg, tol, max_iters, stop, unroll)


__all__ = [
    "AndersonState",
    "anchor_weight",
    "anchored_value_iteration",
    "anderson_value_iteration",
    "anderson_weights",
]
