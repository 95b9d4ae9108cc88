"""The one loop every discounted-control solver in :mod:`jaxrl.dp` runs.

Generalized policy iteration (Sutton & Barto 2018, section 4.6) with a pluggable update:

    v_0 given;  repeat:  q = backup(v);  u = max_a q;  pi = greedy(q);  v = update(pi, u, v, ...)

``update`` is ``u`` for value iteration, ``T_pi^{m-1} u`` for modified policy iteration,
``v_pi`` for policy iteration, a Krylov solve for inexact policy iteration
(:mod:`jaxrl.dp.krylov`), and an anchored or Anderson-extrapolated point for the accelerated
value iterations (:mod:`jaxrl.dp.accelerated`). Every solver therefore shares the result record
:class:`DPResult`, the stop rules and the epsilon-optimality certificate below.

Stopping (``stop=``):

* ``"norm"`` (default) -- ``delta = max_s |u(s) - v(s)| < tol`` (plus the float precision floor
  of :mod:`jaxrl.dp.stopping`).
* ``"span"`` -- ``error_bound < tol`` with ``error_bound = gamma / (1 - gamma) * span(u - v)``,
  ``span(x) = max x - min x``. Then the greedy policy is ``tol``-optimal:
  ``v* - v_pi <= error_bound`` everywhere (MacQueen's bounds; Puterman Thm 6.6.6), because for
  *any* ``v`` and ``pi`` greedy w.r.t. ``T v``, ``Tv + gamma/(1-gamma) min(Tv - v) <= v_pi <= v*
  <= Tv + gamma/(1-gamma) max(Tv - v)``. The certificate holds whatever produced ``v``, so
  extrapolated and inexactly evaluated iterates are certified the same way. Needs ``gamma < 1``.
* ``"none"`` -- exactly ``max_iters`` iterations (benchmarks).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxrl.config import check_choice, check_positive_int, is_concrete
from jaxrl.dp.backup import (
    Model,
    check_model,
    default_tie_tol,
    greedy_policy,
    mask_terminal,
    q_from,
)
from jaxrl.dp.evaluation import initial_values
from jaxrl.dp.memory import check_model_memory
from jaxrl.dp.stopping import (
    STALL_ULPS,
    check_loop_args,
    check_stop,
    init_stop_state,
    resolution,
    unrolled_while,
)

STOPS = ("norm", "span", "none")

# update(pi, u, v_prev, aux, i) -> (v, aux, sweeps): the next iterate from u = T v_prev, the
# solver's own state ``aux`` and the number of backups ``i`` done so far; ``sweeps`` counts the
# expectation sweeps / Krylov matvecs it spent (int32 []).
Update = Callable[[jax.Array, jax.Array, jax.Array, Any, jax.Array], tuple[jax.Array, Any, Any]]


class DPResult(NamedTuple):
    """Result of a DP solver (batched: every field gains a leading ``[B]``)."""

    values: jax.Array  # [S] u = max_a q, the latest value iterate
    q: jax.Array  # [S, A] backup of the values before the last update
    policy: jax.Array  # [S] int32 greedy w.r.t. q (lowest index among ties)
    iterations: jax.Array  # [] int32 Bellman optimality backups done
    delta: jax.Array  # [] max_s |u(s) - v(s)| of the last backup
    converged: jax.Array  # [] bool: stop criterion met (see module docstring)
    error_bound: jax.Array  # [] gamma/(1-gamma) span(u - v) >= max_s v*(s) - v_policy(s)
    evaluation_sweeps: jax.Array  # [] int32 expectation sweeps / matvecs of the updates


class _Carry(NamedTuple):
    v: jax.Array  # [S] values that were backed up
    q: jax.Array  # [S, A]
    u: jax.Array  # [S] max_a q
    pi: jax.Array  # [S] policy the next update uses
    i: jax.Array  # [] backups done
    sweeps: jax.Array  # [] evaluation sweeps done
    delta: jax.Array
    bound: jax.Array
    done: jax.Array
    converged: jax.Array
    stop: object  # StopState
    aux: Any  # the update's own state


def span(x: jax.Array) -> jax.Array:
    """``max x - min x``."""
    return jnp.max(x) - jnp.min(x)


def error_bound(gamma: jax.Array, diff: jax.Array) -> jax.Array:
    """``gamma / (1 - gamma) span(diff)`` (``inf`` at ``gamma = 1`` unless the span is 0)."""
    sp = span(diff)
    factor = jnp.where(gamma < 1, gamma / jnp.where(gamma < 1, 1 - gamma, 1.0), jnp.inf)
    return jnp.where(sp > 0, factor * sp, jnp.zeros((), diff.dtype))


def gpi(
    model: Model,
    r: jax.Array,
    v0: jax.Array,
    update: Update,
    tol,
    max_iters: int,
    stop: str,
    keep_policy: bool = False,
    unroll: int = 1,
    aux0: Any = None,
) -> DPResult:
    """The shared loop. ``r [S, A]`` is the expected reward; see :data:`Update` for ``update``.

    ``keep_policy`` (policy iteration): keep the current action unless another is better by
    more than the tie tolerance, and stop when the policy is stable or values stop improving.
    """
    gamma = model.gamma

    def backup(v, pi_prev, stop_state, flat):
        """One optimality backup and the stop test; ``flat``: evaluated values stopped improving."""
        q = q_from(model, r, v)
        u = jnp.max(q, axis=-1)
        diff = u - mask_terminal(model, v)
        delta = jnp.max(jnp.abs(diff))
        bound = error_bound(gamma, diff)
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
        v, aux, sweeps = update(c.pi, c.u, c.v, c.aux, c.i)
        flat = jnp.zeros((), bool)
        if keep_policy:  # policy iteration: values are monotone, so no gain means done
            flat = jnp.max(v - c.v) <= STALL_ULPS * resolution(v)
        pi_prev = c.pi if keep_policy else None
        q, u, pi, delta, bound, done, conv, stop_state = backup(v, pi_prev, c.stop, flat)
        sweeps = c.sweeps + jnp.asarray(sweeps, jnp.int32)
        return _Carry(v, q, u, pi, c.i + 1, sweeps, delta, bound, done, conv, stop_state, aux)

    def cond(c: _Carry):
        return (c.i < max_iters) & ~c.done

    no = jnp.zeros((), bool)  # the first backup has no previous policy to keep
    q, u, pi, delta, bound, done, conv, stop_state = backup(v0, None, init_stop_state(v0.dtype), no)
    one, zero = jnp.ones((), jnp.int32), jnp.zeros((), jnp.int32)
    init = _Carry(v0, q, u, pi, one, zero, delta, bound, done, conv, stop_state, aux0)
    c = unrolled_while(cond, body, init, unroll)
    return DPResult(
        values=c.u,
        q=c.q,
        policy=greedy_policy(c.q),
        iterations=c.i,
        delta=c.delta,
        converged=c.converged,
        error_bound=c.bound,
        evaluation_sweeps=c.sweeps,
    )


def check_common(model: Model, tol, max_iters: int, stop: str, solver: str, **memory) -> None:
    """Checks every solver's public wrapper runs before tracing (``memory``: options of
    :func:`jaxrl.dp.memory.memory_estimate`, e.g. the Anderson memory)."""
    check_model(model)
    check_model_memory(model, solver, **memory)
    check_loop_args(tol, max_iters)
    check_choice("stop", stop, STOPS)
    if stop == "span" and is_concrete(model.gamma) and float(model.gamma) >= 1.0:
        raise ValueError(
            "stop='span' bounds the error by gamma/(1-gamma) span(Tv - v), which needs gamma < 1; "
            "use stop='norm' for undiscounted problems"
        )


def check_solver(
    model: Model, v0, tol, max_iters: int, stop: str, unroll: int, solver: str, **memory
) -> jax.Array:
    """The checks of a :func:`gpi` solver's public wrapper, before tracing: :func:`check_common`,
    ``unroll`` and ``v0``. Returns the initial values ``[S]`` (zeros when ``v0`` is None)."""
    check_common(model, tol, max_iters, stop, solver, **memory)
    check_positive_int("unroll", unroll)
    return initial_values(model, v0)


__all__ = [
    "DPResult",
    "STOPS",
    "Update",
    "check_common",
    "check_solver",
    "error_bound",
    "gpi",
    "span",
]
