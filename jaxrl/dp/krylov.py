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

``preconditioner="amg"`` makes the GMRES solves flexible GMRES preconditioned by a V-cycle of
aggregation AMG (:mod:`jaxrl.dp.multigrid`), to the tighter inner tolerance
``forcing (1 - gamma) ||T v - v||_inf``; ``start="uniform"`` first evaluates the uniform random
policy (a stochastic start: one solve spreads the rewards over the whole state space).
:func:`policy_evaluation_amg` is the preconditioned solve alone.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl.config import check_choice, check_positive_int, check_range
from jaxrl.dp.backup import (
    HIGHEST,
    Model,
    chain_apply,
    check_model,
    check_policy,
    mask_terminal,
    policy_chain,
    q_from,
    uniform_policy,
)
from jaxrl.dp.gpi import DPResult, check_solver, gpi
from jaxrl.dp.memory import check_model_memory
from jaxrl.dp.multigrid import (
    AMGHierarchy,
    AMGOptions,
    amg_cycle,
    amg_operators,
    build_hierarchy,
    model_pattern,
)

KRYLOV = ("gmres", "bicgstab")
PRECONDITIONERS = (None, "amg")
STARTS = ("v0", "uniform")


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


class _ArnoldiState(NamedTuple):
    V: jax.Array  # [m + 1, S] orthonormal Krylov basis
    Z: jax.Array  # [m, S] preconditioned basis (flexible GMRES; [0, S] otherwise)
    R: jax.Array  # [m + 1, m] Hessenberg matrix, rotated to upper triangular
    Q: jax.Array  # [m + 1, m + 1] product of the Givens rotations so far (Q H = R)
    beta: jax.Array  # [] ||r_0||_2 (the least-squares right-hand side is beta e_1)
    j: jax.Array  # [] int32 Arnoldi steps done
    res: jax.Array  # [] sup-norm of the current least-squares residual


def gmres(
    matvec, b: jax.Array, x0: jax.Array, atol, max_iters: int, restart: int, precond=None,
    precond_cost: int = 0,
) -> KrylovResult:  # fmt: skip
    """Restarted GMRES(``restart``) (Saad & Schultz 1986) until ``||b - A x||_inf <= atol``.

    Arnoldi with twice-applied classical Gram-Schmidt; the least-squares problem is kept in
    QR form by Givens rotations, so the residual vector ``V (beta e_1 - H y)`` of every step
    is known and its sup-norm ends a cycle early once it is below ``atol``; the residual is
    recomputed from ``x`` after every cycle (``j + 2`` matvecs for a cycle of ``j <= restart``
    steps, at most ``max(1, max_iters // restart)`` cycles). With ``precond`` (``r -> z``, an
    approximate ``A^{-1} r``) it is flexible GMRES (Saad 1993, right-preconditioned: the
    vectors ``Z [restart, S]`` are kept, so the preconditioner may vary); each application
    counts as ``precond_cost`` matvecs. Jittable and vmappable.
    """
    m = restart
    cycles = max(1, max_iters // m)
    dtype = b.dtype
    S = b.shape[0]
    rows = jnp.arange(m + 1)
    flexible = precond is not None

    def step(st: _ArnoldiState) -> _ArnoldiState:
        j = st.j
        z = precond(st.V[j]) if flexible else st.V[j]
        Z = st.Z.at[j].set(z) if flexible else st.Z
        w = matvec(z)
        keep = (rows <= j).astype(dtype)
        h = keep * jnp.matmul(st.V, w, precision=HIGHEST)
        w = w - jnp.matmul(h, st.V, precision=HIGHEST)
        h2 = keep * jnp.matmul(st.V, w, precision=HIGHEST)  # re-orthogonalise (CGS2)
        w = w - jnp.matmul(h2, st.V, precision=HIGHEST)
        hn = jnp.linalg.norm(w)
        col = (h + h2).at[j + 1].set(hn)
        V = st.V.at[j + 1].set(w / jnp.where(hn > 0, hn, 1.0))
        col = jnp.matmul(st.Q, col, precision=HIGHEST)  # the earlier rotations
        d = jnp.hypot(col[j], col[j + 1])
        safe = jnp.where(d > 0, d, 1.0)
        c, s = jnp.where(d > 0, col[j] / safe, 1.0), jnp.where(d > 0, col[j + 1] / safe, 0.0)
        col = col.at[j].set(d).at[j + 1].set(0.0)
        qj, qj1 = st.Q[j], st.Q[j + 1]  # rotate rows j, j + 1 of Q: [[c, s], [-s, c]]
        Q = st.Q.at[j].set(c * qj + s * qj1).at[j + 1].set(-s * qj + c * qj1)
        # least-squares residual beta e_1 - H y = Q^T (0, ..., 0, g_{j+1}), g = beta Q e_1
        coef = Q[j + 1] * (Q[j + 1, 0] * st.beta)
        res = _norm(jnp.matmul(coef, V, precision=HIGHEST))
        return _ArnoldiState(V, Z, st.R.at[:, j].set(col), Q, st.beta, j + 1, res)

    def cycle(c):
        x, _, k, mv = c
        r = b - matvec(x)
        beta = jnp.linalg.norm(r)
        V = jnp.zeros((m + 1, S), dtype).at[0].set(r / jnp.where(beta > 0, beta, 1.0))
        st = _ArnoldiState(
            V, jnp.zeros((m if flexible else 0, S), dtype), jnp.zeros((m + 1, m), dtype),
            jnp.eye(m + 1, dtype=dtype), beta, jnp.zeros((), jnp.int32), _norm(r),
        )  # fmt: skip
        st = jax.lax.while_loop(lambda st: (st.j < m) & (st.res > atol), step, st)
        # back-substitution on the leading j x j block (identity beyond it)
        used = jnp.arange(m) < st.j
        R = jnp.where(used[:, None] & used[None, :], st.R[:m], 0.0) + jnp.diag(
            jnp.where(used, 0.0, 1.0))  # fmt: skip
        g = beta * st.Q[:m, 0]
        y = jax.scipy.linalg.solve_triangular(R, jnp.where(used, g, 0.0), lower=False)
        x_new = x + jnp.matmul(y, st.Z if flexible else st.V[:m], precision=HIGHEST)
        res = _norm(b - matvec(x_new))
        ok = jnp.isfinite(res)
        cost = 1 + (precond_cost if flexible else 0)
        return jnp.where(ok, x_new, x), jnp.where(ok, res, -1.0), k + 1, mv + 2 + cost * st.j

    def cond(c):
        x, res, k, mv = c
        return (k < cycles) & (res > atol)

    zero = jnp.zeros((), jnp.int32)
    x, res, k, mv = jax.lax.while_loop(cond, cycle, (x0, _norm(b - matvec(x0)), zero, zero))
    return KrylovResult(x, jnp.abs(res), 1 + mv)


def _policy_system(model: Model, chain, r_pi):
    """``(matvec, b)`` of ``(I - gamma P_pi) v = r_pi`` with identity rows at terminal states."""

    def matvec(x):
        y = x - model.gamma * chain_apply(chain, mask_terminal(model, x))
        return jnp.where(model.terminal, x, y)

    return matvec, mask_terminal(model, r_pi)


def _krylov_update(
    model: Model, r, krylov: str, forcing, inner_max_iters: int, restart: int, amg=None
):
    """The iPI update; ``amg = (hierarchy, options)`` preconditions GMRES with a V-cycle."""

    def update(pi, u, v_prev, aux, i):
        chain, r_pi = policy_chain(model, pi, r)
        matvec, b = _policy_system(model, chain, r_pi)
        atol = forcing * _norm(u - mask_terminal(model, v_prev))
        if amg is not None:  # on the scale of the value error: ||v - v_pi|| <= res / (1 - gamma)
            atol = atol * (1 - model.gamma)
        x0 = mask_terminal(model, u)
        if krylov == "bicgstab":
            out = bicgstab(matvec, b, x0, atol, inner_max_iters)
        elif amg is not None:
            hierarchy, options = amg
            ops = amg_operators(hierarchy, model, pi)
            precond = partial(amg_cycle, hierarchy, ops, matvec, options=options)
            cost = options.fine_matvecs
            out = gmres(matvec, b, x0, atol, inner_max_iters, restart, precond, cost)
        else:
            out = gmres(matvec, b, x0, atol, inner_max_iters, restart)
        x, matvecs = out.x, out.matvecs
        # safeguard: never return a point with a larger linear residual than the start x0 = u
        # (BiCGSTAB's residual is not monotone; a stalled solve can end far from x0)
        res_x, res_0 = (_norm(b - matvec(y)) for y in (x, x0))
        good = jnp.isfinite(res_x) & (res_x <= res_0)
        return jnp.where(good, mask_terminal(model, x), x0), aux, matvecs + 2

    return update


_STATIC = ("krylov", "inner_max_iters", "restart", "max_iters", "stop", "unroll",
           "preconditioner", "start", "amg")  # fmt: skip


@partial(jax.jit, static_argnames=_STATIC)
def _inexact_policy_iteration(
    model, v0, forcing, tol, krylov, inner_max_iters, restart, max_iters, stop, unroll,
    preconditioner, start, amg, hierarchy,
):  # fmt: skip
    r = model.expected_reward()
    precond = None
    if preconditioner == "amg":
        precond = (build_hierarchy(model, amg) if hierarchy is None else hierarchy, amg)
    update = _krylov_update(model, r, krylov, forcing, inner_max_iters, restart, precond)
    if start == "v0":
        return gpi(model, r, v0, update, tol, max_iters, stop, False, unroll)
    # stochastic start: evaluate the uniform random policy (one inexact solve, its forcing
    # tolerance from the backup of v0, counted as one iteration)
    u0 = jnp.max(q_from(model, r, v0), axis=-1)
    v_start, _, sweeps0 = update(uniform_policy(model), u0, v0, None, 0)
    res = gpi(model, r, v_start, update, tol, max_iters - 1, stop, False, unroll)
    return res._replace(iterations=res.iterations + 1,
                        evaluation_sweeps=res.evaluation_sweeps + sweeps0)  # fmt: skip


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
    preconditioner: str | None = None,
    start: str = "v0",
    amg: AMGOptions | None = None,
    hierarchy: AMGHierarchy | None = None,
) -> DPResult:
    """Inexact policy iteration, policy evaluation by a matrix-free Krylov solve (madupite).

    Args:
      model: dense :class:`TabularMDP` or :class:`SparseMDP` (one MDP; ``jax.vmap`` batches).
      tol, max_iters, stop, v0, unroll: as in :func:`jaxrl.dp.value_iteration` (``max_iters``
        counts outer iterations = optimality backups).
      krylov: ``"gmres"`` or ``"bicgstab"``.
      forcing: inner tolerance relative to the outer residual ``||T v - v||_inf``, in ``(0, 1)``.
      inner_max_iters: iteration limit of each inner solve (BiCGSTAB iterations; GMRES
        steps, rounded down to whole restart cycles).
      restart: GMRES restart length.
      preconditioner: ``None`` or ``"amg"``: flexible GMRES preconditioned by one
        aggregation-AMG V-cycle (:mod:`jaxrl.dp.multigrid`) per step (GMRES only).
      start: ``"v0"`` (the greedy policy of ``T v0``) or ``"uniform"``: first evaluate the
        uniform random policy (stochastic start; one more inexact solve, counted as one
        iteration), which spreads rewards over the whole state space in one linear solve.
      amg: :class:`AMGOptions` of the hierarchy and the cycle (default ``AMGOptions()``).
      hierarchy: a prebuilt :func:`jaxrl.dp.amg_setup` of this model (default: built inside,
        once per call; pass one to reuse it or to time the set-up apart).

    Returns:
      :class:`DPResult`; ``evaluation_sweeps`` counts the Krylov matvecs (each as costly as
      one expectation sweep ``P_pi v``, ``A`` times cheaper than an optimality backup) and,
      with ``preconditioner="amg"``, ``AMGOptions.fine_matvecs`` per V-cycle for its finest
      level (coarse levels and the set-up are not counted).
    """
    check_choice("krylov", krylov, KRYLOV)
    check_positive_int("restart", restart)
    check_range("forcing", forcing, 0.0, 1.0, low_open=True, high_open=True)
    check_positive_int("inner_max_iters", inner_max_iters)
    check_choice("preconditioner", preconditioner, PRECONDITIONERS)
    check_choice("start", start, STARTS)
    if preconditioner == "amg" and krylov != "gmres":
        raise ValueError(f"preconditioner='amg' needs krylov='gmres', got krylov={krylov!r}")
    if preconditioner is None and (amg is not None or hierarchy is not None):
        raise ValueError("amg= and hierarchy= need preconditioner='amg'")
    if start == "uniform" and max_iters < 2:
        raise ValueError(f"start='uniform' needs max_iters >= 2, got {max_iters!r}")
    amg = check_amg(model, amg, hierarchy) if preconditioner == "amg" else None
    name = "inexact_policy_iteration"
    v0 = check_solver(model, v0, tol, max_iters, stop, unroll, name, restart=restart,
                      preconditioner=preconditioner)  # fmt: skip
    forcing = jnp.asarray(forcing, v0.dtype)
    return _inexact_policy_iteration(
        model, v0, forcing, tol, krylov, inner_max_iters, restart, max_iters, stop, unroll,
        preconditioner, start, amg, hierarchy,
    )  # fmt: skip


def check_amg(model: Model, amg: AMGOptions | None, hierarchy: AMGHierarchy | None):
    """``amg`` (default ``AMGOptions()``) after checking it and ``hierarchy`` against ``model``."""
    amg = AMGOptions() if amg is None else amg
    if not isinstance(amg, AMGOptions):
        raise ValueError(f"amg must be an AMGOptions, got {type(amg).__name__}")
    if hierarchy is not None:
        if not isinstance(hierarchy, AMGHierarchy):
            raise ValueError("hierarchy must be the AMGHierarchy of dp.amg_setup(model)")
        entries = model.num_states * (1 + model.num_actions * model_pattern(model).shape[-1])
        first = hierarchy.levels[0] if hierarchy.levels else None  # none: a direct solve
        if first is not None and (first.agg.shape != (model.num_states,)
                                  or first.dest.shape != (entries,)):  # fmt: skip
            raise ValueError(
                f"hierarchy does not belong to this model: its finest level has "
                f"{first.agg.shape[-1]} states and {first.dest.shape[-1]} entries, the model "
                f"{model.num_states} and {entries}"
            )
    return amg


# --- AMG-preconditioned policy evaluation -----------------------------------------------------


class AMGEvaluation(NamedTuple):
    """Result of :func:`policy_evaluation_amg` (batched: a leading ``[B]``)."""

    values: jax.Array  # [S] v_pi
    residual: jax.Array  # [] ||r_pi - (I - gamma P_pi) v||_inf
    matvecs: jax.Array  # [] int32 finest-level operator applications (cycles included)
    converged: jax.Array  # [] bool residual <= tol


@partial(jax.jit, static_argnames=("max_iters", "restart", "amg"))
def _policy_evaluation_amg(model, policy, tol, max_iters, restart, amg, hierarchy):
    hierarchy = build_hierarchy(model, amg) if hierarchy is None else hierarchy
    chain, r_pi = policy_chain(model, policy)
    matvec, b = _policy_system(model, chain, r_pi)
    ops = amg_operators(hierarchy, model, policy)
    precond = partial(amg_cycle, hierarchy, ops, matvec, options=amg)
    out = gmres(matvec, b, jnp.zeros_like(b), tol, max_iters, restart, precond, amg.fine_matvecs)
    return AMGEvaluation(mask_terminal(model, out.x), out.residual, out.matvecs,
                         out.residual <= tol)  # fmt: skip


def policy_evaluation_amg(
    model: Model,
    policy: jax.Array,
    tol: float = 1e-8,
    max_iters: int = 200,
    restart: int = 20,
    amg: AMGOptions | None = None,
    hierarchy: AMGHierarchy | None = None,
) -> AMGEvaluation:
    """``v_pi`` by flexible GMRES preconditioned with aggregation AMG, to a residual ``tol``.

    Solves ``(I - gamma P_pi) v = r_pi`` (terminal rows ``v = 0``) until
    ``||r_pi - (I - gamma P_pi) v||_inf <= tol``, so ``||v - v_pi||_inf <= tol / (1 - gamma)``.
    ``policy``: ``[S]`` actions or ``[S, A]`` probabilities; ``max_iters``: GMRES steps
    (rounded down to whole restart cycles); ``amg``, ``hierarchy``: as in
    :func:`inexact_policy_iteration`. ``O(S A K)`` memory: usable where
    :func:`jaxrl.dp.policy_evaluation_exact` (``O(S^2)``) is not.
    """
    check_model(model)
    policy = check_policy(model, policy)
    check_range("tol", tol, 0.0, low_open=True)
    check_positive_int("max_iters", max_iters)
    check_positive_int("restart", restart)
    amg = check_amg(model, amg, hierarchy)
    check_model_memory(model, "policy_evaluation", restart=restart, preconditioner="amg")
    tol = jnp.asarray(tol, model.gamma.dtype)
    return _policy_evaluation_amg(model, policy, tol, max_iters, restart, amg, hierarchy)


__all__ = [
    "KRYLOV",
    "PRECONDITIONERS",
    "STARTS",
    "AMGEvaluation",
    "KrylovResult",
    "bicgstab",
    "gmres",
    "inexact_policy_iteration",
    "policy_evaluation_amg",
]
