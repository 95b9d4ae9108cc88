"""When to stop a contraction iteration, in float32 as well as float64.

Every iterative solver in :mod:`jaxrl.dp` stops on the sup-norm update
``delta = max_s |v_{k+1}(s) - v_k(s)|`` (or on a span bound, see :mod:`jaxrl.dp.control`).
A tolerance such as ``1e-8`` is below the float32 resolution of values around 20 (one ulp of
20 is ``1.9e-6``), so two more rules make the loop stop sensibly in any dtype:

* **precision floor** -- stop when ``delta <= FLOOR_ULPS * eps(dtype) * max|v|``: the update
  is at the rounding level of the largest value, and iterating further cannot make the values
  more accurate by more than a few ulps. This counts as converged: the effective tolerance is
  ``max(tol, FLOOR_ULPS * eps * max|v|)``.
* **stall** -- stop when ``delta`` is within ``STALL_ULPS`` ulps of ``max|v|`` and has not
  reached a new minimum for ``PATIENCE`` iterations (non-deterministic reductions can make
  the rounding noise cycle above the floor). This does **not** count as converged.

In float64 the floor is ``~4e-16 max|v|``, so ``tol = 1e-8`` is what stops the loop.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl.config import check_positive_int, check_range

FLOOR_ULPS = 2.0
STALL_ULPS = 64.0
PATIENCE = 1000


class StopState(NamedTuple):
    best: jax.Array  # [] smallest delta seen so far
    since_best: jax.Array  # [] int32 iterations since ``best`` last decreased


def init_stop_state(dtype) -> StopState:
    return StopState(jnp.asarray(jnp.inf, dtype), jnp.zeros((), jnp.int32))


def resolution(v: jax.Array) -> jax.Array:
    """``eps(dtype) * max|v|`` (between one and two ulps of the largest value)."""
    return jnp.finfo(v.dtype).eps * jnp.max(jnp.abs(v))


def check_stop(
    delta: jax.Array, v: jax.Array, state: StopState
) -> tuple[jax.Array, jax.Array, StopState]:
    """``(at_floor, stalled, new_state)`` for the update ``delta`` that produced ``v``."""
    res = resolution(v)
    at_floor = delta <= FLOOR_ULPS * res
    improved = delta < state.best
    since = jnp.where(improved, 0, state.since_best + 1)
    state = StopState(jnp.minimum(delta, state.best), since)
    stalled = (delta <= STALL_ULPS * res) & (since >= PATIENCE)
    return at_floor, stalled, state


def unrolled_while(cond, body, init, unroll: int = 1):
    """``lax.while_loop(cond, body, init)`` doing ``unroll`` bodies per check of ``cond``.

    Steps after ``cond`` turns false inside a chunk are discarded (``where``), so the result
    equals the plain loop's; only the number of loop-condition checks changes. Meant for small
    models on GPUs, where a library sweep costs ~7 us more than a bare unrolled ``fori_loop``
    sweep (H100, S = 1024). Costs up to ``unroll - 1`` wasted steps at the end.
    """
    if unroll == 1:
        return jax.lax.while_loop(cond, body, init)

    def chunk(c):
        for _ in range(unroll):
            keep = cond(c)
            new = body(c)
            c = jax.tree.map(lambda n, o: jnp.where(keep, n, o), new, c)
        return c

    return jax.lax.while_loop(cond, chunk, init)


def check_loop_args(tol, max_iters: int) -> None:
    """``ValueError`` for a negative/NaN ``tol`` or a non-positive ``max_iters``."""
    check_range("tol", tol, 0.0)
    check_positive_int("max_iters", max_iters)


__all__ = [
    "FLOOR_ULPS",
    "PATIENCE",
    "STALL_ULPS",
    "StopState",
    "check_loop_args",
    "check_stop",
    "init_stop_state",
    "resolution",
    "unrolled_while",
]
