"""Finite-horizon dynamic programming (backward induction, Puterman 1994 section 4.5).

``V_0 = 0`` and ``V_k(s) = max_a [r(s, a) + gamma sum_s' P(s'|s, a) V_{k-1}(s')]`` is the best
expected (discounted) return with ``k`` steps to go. The optimal non-stationary policy takes
``policies[k - 1]`` when ``k`` steps remain.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl.config import check_positive_int
from jaxrl.dp.backup import Model, check_model, greedy_policy, q_from


class FiniteHorizonResult(NamedTuple):
    """Backward-induction tables (batched: every field gains a leading ``[B]``)."""

    values: jax.Array  # [H + 1, S] values[k] = optimal value with k steps to go (values[0] = 0)
    policies: jax.Array  # [H, S] int32 policies[k - 1] = greedy action with k steps to go


@partial(jax.jit, static_argnames=("horizon",))
def _finite_horizon_values(model, terminal_values, horizon):
    r = model.expected_reward()

    def step(v, _):
        q = q_from(model, r, v)
        v_next = jnp.max(q, axis=-1)
        return v_next, (v_next, greedy_policy(q))

    _, (values, policies) = jax.lax.scan(step, terminal_values, None, length=horizon)
    values = jnp.concatenate([terminal_values[None], values], axis=0)
    return FiniteHorizonResult(values, policies)


def finite_horizon_values(
    model: Model, horizon: int, terminal_values: jax.Array | None = None
) -> FiniteHorizonResult:
    """Optimal ``k``-step values for ``k = 0..horizon`` and the per-step greedy policies.

    Args:
      model: dense or sparse MDP (its ``gamma`` discounts each step; use 1 for plain sums).
      horizon: number of steps ``H >= 0`` (a Python int: it is the table's length).
      terminal_values: ``V_0`` ``[S]`` (default 0).

    Returns:
      :class:`FiniteHorizonResult` ``(values [H + 1, S], policies [H, S])``.
    """
    check_model(model)
    check_positive_int("horizon", horizon, allow_zero=True)
    S = model.num_states
    dtype = model.gamma.dtype
    if terminal_values is None:
        terminal_values = jnp.zeros(S, dtype)
    terminal_values = jnp.asarray(terminal_values, dtype)
    if terminal_values.shape != (S,):
        raise ValueError(f"terminal_values must have shape [S]={(S,)}, got {terminal_values.shape}")
    return _finite_horizon_values(model, terminal_values, horizon)


__all__ = ["FiniteHorizonResult", "finite_horizon_values"]
