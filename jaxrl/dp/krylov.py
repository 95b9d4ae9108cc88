"""Inexact policy iteration with Krylov policy evaluation (matrix-free).

Each outer iteration does one optimality backup ``u = T v`` (greedy ``pi``), then solves the
policy's Bellman equation ``(I - gamma P_pi) v = r_pi`` (terminal rows: ``v = 0``) *inexactly*
with a Krylov method started at ``u``, to the forcing tolerance

    ||r_pi - (I - gamma P_pi) v||_inf <= forcing * ||T v_prev - v_prev||_inf,

which ties the inner accuracy to the outer Bellman residual (Gargiani, Zanelli, Liao-McPherson,
Summers & Lygeros 2024, "Inexact policy iteration methods for large-scale Markov decision
processes", and their solver *madupite*; Dembo, Eisenstat & Steihaug 1982 for forcing terms).
``P_pi`` is never formed: the matvec is :func:`jaxrl.dp.backup.chain_apply`, a batched matvec
for dense models and a gather for sparse ones, so memory stays ``O(S K)``.

Krylov methods (both implemented here, so that their matvecs are counted in
``DPResult.evaluation_sweeps`` and their residuals measured in the sup-norm of the stop rules):
``"gmres"`` (restarted GMRES, the default: its residual decreases monotonically within a cycle)
and ``"bicgstab"`` (van der Vorst 1992: two matvecs per iteration, no restarts, but an erratic
residual; on slowly mixing models at ``gamma`` near 1 it needs many more outer iterations).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl.config import check_choice, check_positive_int, check_range
from jaxrl.dp.backup import HIGHEST, Model, chain_apply, mask_terminal, policy_chain
from jaxrl.dp.gpi import DPResult, check_solver, gpi

KRYLOV = ("gmres", "bicgstab")


def _norm(x: jax.Array) -> jax.Array:
    """The sup-norm, in which DP residuals (and the forcing condition) are measured."""
    return jnp.max(jnp.abs(x))


class KrylovResult(NamedTuple):
    x: jax.Array  # [S] approximate solution
    residual: jax.Array  # [] ||b - A x||_inf
    matvecs: jax.Array  # [] int32 products with A


class _BiCGState(NamedTuple):
    x: jax.Array  # [S] iterate
    r: jax.Array  # [S] residual b - A x
    p: jax.Array  # [S] search direction
    v: jax.Array  # [S] A p
    rho: jax.Array  # [] <r_hat, r> of the previous iteration
    alpha: jax.Array  # []
    omega: jax.Array  # []
    k: jax.Array  # [] int32 iterations done
    res: jax.Array  # [] ||r||_inf
    broken: jax.Array  # [] bool a breakdown stopped the loop


def bicgstab(matvec, b: jax.Array, x0: jax.Array, atol, max_iters: int) -> KrylovResult:
    """BiCGSTAB (van der Vorst 1992) for ``A x = b`` until ``||b - A x||_inf <= atol``.

    Two matvecs per iteration, at most ``max_iters`` iterations; stops early on a breakdown
    (a zero denominator or a non-finite residual), returning the iterate before it. Jittable
    and vmappable.
    """
    dtype = b.dtype
    zero, one = jnp.zeros((), dtype), jnp.ones((), dtype)

    def safe_div(a, c):
        ok = c != 0
        return jnp.where(ok, a / jnp.where(ok, c, 1.0), zero), ok

    r0 = b - matvec(x0)
    r_hat = r0
    init = _BiCGState(x0, r0, jnp.zeros_like(b), jnp.zeros_like(b), one, one, one,
                      jnp.zeros((), jnp.int32), _norm(r0), jnp.zeros((), bool))  # fmt: skip

    def cond(c: _BiCGState):
        return (c.k < max_iters) & (c.res > atol) & ~c.broken

    def body(c: _BiCGState) -> _BiCGState:
        rho = jnp.vdot(r_hat, c.r)
        t1, ok1 = safe_div(rho, c.rho)
        t2, ok2 = safe_div(c.alpha, c.omega)
        p = c.r + t1 * t2 * (c.p - c.omega * c.v)
        v = matvec(p)
        alpha, ok3 = safe_div(rho, jnp.vdot(r_hat, v))
        s = c.r - alpha * v
        t = matvec(s)
        omega, ok4 = safe_div(jnp.vdot(t, s), jnp.vdot(t, t))
        r = s - omega * t
        res = _norm(r)
        broken = ~(ok1 & ok2 & ok3 & ok4) | ~jnp.isfinite(res)
        new = _BiCGState(c.x + alpha * p + omega * s, r, p, v, rho, alpha, omega, c.k + 1, res,
                         broken)  # fmt: skip
        keep = c._replace(k=c.k + 1, broken=broken)
        return jax.tree.map(lambda a, o: jnp.where(broken, o, a), new, keep)

    c = jax.lax.while_loop(cond, body, init)
    return KrylovResult(c.x, c.res, 1 + 2 * c.k)


def gmres(matvec, b: jax.Array, x0: jax.Array, atol, max_iters: int, restart: int) -> KrylovResult:
    """Restarted GMRES(``restart``) (Saad & Schultz 1986) until ``||b - A x||_inf <= atol``.

    Arnoldi with twice-applied classical Gram-Schmidt, the small least-squares problem solved by
    ``lstsq``; the residual is recomputed from ``x`` after every cycle (``restart + 2`` matvecs
    per cycle, at most ``max(1, max_iters // restart)`` cycles). Jittable and vmappable.
    """
    m = restart
    cycles = max(1, max_iters // m)
    dtype = b.dtype
    rows = jnp.arange(m + 1)

    def cycle(c):
        x, _, k = c
        r = b - matvec(x)
        beta = jnp.linalg.norm(r)
        V = jnp.zeros((m + 1, b.shape[0]), dtype).at[0].set(r / jnp.where(beta > 0, beta, 1.0))
        H = jnp.zeros((m + 1, m), dtype)

        def arnoldi(j, VH):
            V, H = VH
            w = matvec(V[j])
            keep = (rows <= j).astype(dtype)
            h = keep * jnp.matmul(V, w, precision=HIGHEST)
            w = w - jnp.matmul(h, V, precision=HIGHEST)
            h2 = keep * jnp.matmul(V, w, precision=HIGHEST)  # re-orthogonalise (CGS2)
            w = w - jnp.matmul(h2, V, precision=HIGHEST)
            hn = jnp.linalg.norm(w)
            col = (h + h2).at[j + 1].set(hn)
            V = V.at[j + 1].set(w / jnp.where(hn > 0, hn, 1.0))
            return V, H.at[:, j].set(col)

        V, H = jax.lax.fori_loop(0, m, arnoldi, (V, H))
        y = jnp.linalg.lstsq(H, jnp.zeros(m + 1, dtype).at[0].set(beta))[0]
        x_new = x + jnp.matmul(y, V[:m], precision=HIGHEST)
        res = _norm(b - matvec(x_new))
        ok = jnp.isfinite(res)
        return jnp.where(ok, x_new, x), jnp.where(ok, res, -1.0), k + 1

    def cond(c):
        x, res, k = c
        return (k < cycles) & (res > atol)

    x, res, k = jax.lax.while_loop(
        cond, cycle, (x0, _norm(b - matvec(x0)), jnp.zeros((), jnp.int32))
    )
    return KrylovResult(x, jnp.abs(res), 1 + (m + 2) * k)


def _policy_system(model: Model, chain, r_pi):
    """``(matvec, b)`` of ``(I - gamma P_pi) v = r_pi`` with identity rows at terminal states."""

    def matvec(x):
        y = x - model.gamma * chain_apply(chain, mask_terminal(model, x))
        return jnp.where(model.terminal, x, y)

    return matvec, mask_terminal(model, r_pi)


def _krylov_update(model: Model, r, krylov: str, forcing, inner_max_iters: int, restart: int):
    def update(pi, u, v_prev, aux, i):
        chain, r_pi = policy_chain(model, pi, r)
        matvec, b = _policy_system(model, chain, r_pi)
        atol = forcing * _norm(u - mask_terminal(model, v_prev))
        x0 = mask_terminal(model, u)
        if krylov == "bicgstab":
            out = bicgstab(matvec, b, x0, atol, inner_max_iters)
            x, matvecs = out.x, out.matvecs
        else:
            out = gmres(matvec, b, x0, atol, inner_max_iters, restart)
            x, matvecs = out.x, out.matvecs
        # safeguard: never return a point with a larger linear residual than the start x0 = u
        # (BiCGSTAB's residual is not monotone; a stalled solve can end far from x0)
        res_x, res_0 = (_norm(b - matvec(y)) for y in (x, x0))
        good = jnp.isfinite(res_x) & (res_x <= res_0)
        return jnp.where(good, mask_terminal(model, x), x0), aux, matvecs + 2

    return update


_STATIC = ("krylov", "inner_max_iters", "restart", "max_iters", "stop", "unroll")


@partial(jax.jit, static_argnames=_STATIC)
def _inexact_policy_iteration(
    model, v0, forcing, tol, krylov, inner_max_iters, restart, max_iters, stop, unroll
):
    r = model.expected_reward()
    update = _krylov_update(model, r, krylov, forcing, inner_max_iters, restart)
    return gpi(model, r, v0, update, tol, max_iters, stop, False, unroll)


def inexact_policy_iteration(
    model: Model,
    tol: float = 1e-8,
    max_iters: int = 10_000,
    stop: str = "norm",
    v0: jax.Array | None = None,
    krylov: str = "gmres",
    forcing: float = 0.1,
    inner_max_iters: int = 1_000,
    restart: int = 20,
    unroll: int = 1,
) -> DPResult:
    """Inexact policy iteration, policy evaluation by a matrix-free Krylov solve (madupite).

    Args:
      model: dense :class:`TabularMDP` or :class:`SparseMDP` (one MDP; ``jax.vmap`` batches).
      tol, max_iters, stop, v0, unroll: as in :func:`jaxrl.dp.value_iteration` (``max_iters``
        counts outer iterations = optimality backups).
      krylov: ``"gmres"`` or ``"bicgstab"``.
      forcing: inner tolerance relative to the outer residual ``||T v - v||_inf``, in ``(0, 1)``.
      inner_max_iters: iteration limit of each inner solve (BiCGSTAB iterations; GMRES
        matvecs, rounded down to whole restart cycles).
      restart: GMRES restart length.

    Returns:
      :class:`DPResult`; ``evaluation_sweeps`` counts the Krylov matvecs (each as costly as
      one expectation sweep ``P_pi v``, ``A`` times cheaper than an optimality backup).
    """
    check_choice("krylov", krylov, KRYLOV)
    check_positive_int("restart", restart)
    check_range("forcing", forcing, 0.0, 1.0, low_open=True, high_open=True)
    check_positive_int("inner_max_iters", inner_max_iters)
    name = "inexact_policy_iteration"
    v0 = check_solver(model, v0, tol, max_iters, stop, unroll, name, restart=restart)
    forcing = jnp.asarray(forcing, v0.dtype)
    return _inexact_policy_iteration(
        model, v0, forcing, tol, krylov, inner_max_iters, restart, max_iters, stop, unroll
    )


__all__ = ["KRYLOV", "KrylovResult", "bicgstab", "gmres", "inexact_policy_iteration"]
