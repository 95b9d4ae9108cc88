"""Aggregation-based algebraic multigrid (AMG) for policy evaluation ``(I - gamma P_pi) v = r``.

A random walk's ``I - gamma P_pi`` is badly conditioned when ``gamma`` is near 1 and the chain
mixes slowly (hitting times grow like ``n^2`` on an ``n x n`` grid): plain Krylov solves stall.
A multigrid V-cycle removes the slow, smooth error components on coarse levels, at ``O(S)``
work per cycle, and is used here as the preconditioner of flexible GMRES
(:mod:`jaxrl.dp.krylov`).

*Hierarchy* (:func:`amg_setup`, once per model; policy-independent): levels of aggregates,
built from the chain of the uniform random policy, whose sparsity pattern contains every
policy's. Each level groups nodes by two passes of pairwise matching (Notay 2010, "An
aggregation-based algebraic multigrid method", ETNA 37; Napov & Notay 2012, "An algebraic
multigrid method with guaranteed convergence rate", SISC 34): a node proposes to its
strongest symmetrised coupling ``|a_ij| + |a_ji|`` among unmatched neighbours (ties broken by a
symmetric hash of the pair), mutual proposals match, for ``rounds`` rounds; a node left over joins the aggregate of its
strongest matched neighbour, and nodes with no matched neighbour are paired by index. Every
aggregate but one has two nodes or more, so a pass at least halves the level, whatever the
graph (a Garnet as well as a grid): the sizes are static and the set-up is one jittable
program. The coarse operator is the Galerkin product ``A_c = R A R^T`` with the
piecewise-constant restriction ``R`` (the sum over an aggregate), stored with at most ``width``
off-diagonal entries per row; the weakest others are lumped onto the diagonal, which keeps the
row sums (``(1 - gamma)`` per state: the constant vector, the slowest mode of every chain, is
represented exactly on every level). The set-up records where every entry of a level goes on
the next one (``dest``), so that :func:`amg_operators` forms the coarse operators of any policy
by one scatter-add per level.

*Cycle* (:func:`amg_cycle`): damped Jacobi pre- and post-smoothing, restriction by aggregate
sums, prolongation by injection scaled by an over-correction factor, and on the coarsest level
a dense inverse formed once per policy (a model with ``S <= coarse_size`` has no levels: the
"cycle" is a direct solve). It is a fixed linear operator for a given policy.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from envs.tabular import SparseMDP
from jaxrl.config import check_positive_int, check_range
from jaxrl.dp.backup import HIGHEST, Model, check_model


@dataclasses.dataclass(frozen=True)
class AMGOptions:
    """Structural and numeric settings of the hierarchy and its V-cycle (hashable: static)."""

    coarse_size: int = 64  # the coarsest level has at most this many nodes (a dense solve)
    width: int = 8  # off-diagonal entries kept per row of a coarse operator
    rounds: int = 4  # handshake rounds of one pairwise matching pass
    sweeps: int = 2  # damped-Jacobi sweeps before and after each coarse correction
    omega: float = 0.7  # Jacobi damping
    overcorrection: float = 2.0  # scale of the coarse correction (1: plain)

    def __post_init__(self):
        for name in ("coarse_size", "width", "rounds", "sweeps"):
            check_positive_int(f"AMGOptions.{name}", getattr(self, name))
        check_range("AMGOptions.omega", self.omega, 0.0, 1.0, low_open=True)
        check_range("AMGOptions.overcorrection", self.overcorrection, 0.0, 3.0, low_open=True)

    @property
    def fine_matvecs(self) -> int:
        """Applications of the finest operator per cycle (smoothing and the residual)."""
        return 2 * self.sweeps + 1


class AMGLevel(NamedTuple):
    """Map from a level to the next, coarser one (``n`` nodes -> ``n_c``)."""

    agg: jax.Array  # [n] int32 aggregate (coarse node) of each node
    dest: jax.Array  # [n * w + n] int32 flat slot on the coarse level of each entry, then diagonal
    cols: jax.Array  # [n_c, width] int32 columns of the coarse operator (padding: the row itself)
    empty: jax.Array  # [n_c] bool coarse node without fine nodes (identity row)


class AMGHierarchy(NamedTuple):
    """Policy-independent structure of the hierarchy (:func:`amg_setup`)."""

    levels: tuple  # of AMGLevel, finest first; levels[0].dest indexes the model's [S, A, K]


class AMGOperators(NamedTuple):
    """The operators of one policy on every level (:func:`amg_operators`)."""

    diag0: jax.Array  # [S] diagonal of the finest operator (its Jacobi weights)
    vals: tuple  # of [n_l, width] off-diagonal values of coarse level l = 1..L
    diag: tuple  # of [n_l] their diagonals
    coarse_inverse: jax.Array  # [n_L, n_L] inverse of the coarsest operator


def model_pattern(model: Model) -> jax.Array:
    """``[S, A, K]`` successor indices of every ``(s, a)`` (dense models: ``K = S``)."""
    if isinstance(model, SparseMDP):
        return model.next_states
    S, A = model.num_states, model.num_actions
    return jnp.broadcast_to(jnp.arange(S, dtype=jnp.int32), (S, A, S))


def _model_probs(model: Model) -> jax.Array:
    return model.probs if isinstance(model, SparseMDP) else model.P


def fine_entries(model: Model, policy: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Entries of ``A = I - gamma P_pi`` over the model's pattern: ``(vals [S, A*K], diag [S])``.

    ``vals[s, a*K + k] = -gamma pi(a|s) P[s, a, k]``, zero on terminal rows and columns (their
    value is 0 by definition, as in the solvers' systems); ``diag`` is 1 (self-loops are entries).
    """
    nxt, probs = model_pattern(model), _model_probs(model)
    S, A, K = nxt.shape
    if jnp.issubdtype(policy.dtype, jnp.integer):
        weight = jax.nn.one_hot(policy, A, dtype=probs.dtype)
    else:
        weight = policy.astype(probs.dtype)
    v = -model.gamma * weight[:, :, None] * probs
    v = jnp.where(model.terminal[:, None, None] | model.terminal[nxt], 0.0, v)
    return v.reshape(S, A * K), jnp.ones(S, probs.dtype)


def _hash01(i: jax.Array, j: jax.Array) -> jax.Array:
    """A symmetric pseudo-random number in ``[0, 1)`` of the pair ``{i, j}`` (tie-breaking)."""
    lo, hi = jnp.minimum(i, j).astype(jnp.uint32), jnp.maximum(i, j).astype(jnp.uint32)
    h = lo * jnp.uint32(0x9E3779B1) ^ (hi + jnp.uint32(0x7F4A7C15)) * jnp.uint32(0x85EBCA77)
    h = (h ^ (h >> 15)) * jnp.uint32(0xC2B2AE3D)
    h = h ^ (h >> 13)
    return (h >> 8).astype(jnp.float32) / 2.0**24


def pairwise_aggregates(cols: jax.Array, vals: jax.Array, rounds: int = 4) -> jax.Array:
    """One pairwise matching pass -> ``agg [n]`` in ``[0, (n + 1) // 2)`` (see the module).

    ``cols, vals [n, w]``: a level's off-diagonal pattern and values (zeros: no coupling).
    """
    n = cols.shape[0]
    rows = jnp.arange(n, dtype=jnp.int32)
    strength = jnp.abs(vals) * (1.0 + 0.5 * _hash01(rows[:, None], cols))
    edge = (strength > 0) & (cols != rows[:, None])

    def best(ok):
        k = jnp.argmax(jnp.where(ok, strength, -1.0), axis=1)
        return jnp.where(ok[rows, k], cols[rows, k], -1)

    def handshake(_, mate):
        free = mate < 0
        cand = best(edge & free[cols] & free[:, None])
        mutual = (cand >= 0) & (cand[jnp.maximum(cand, 0)] == rows)
        return jnp.where(mutual, cand, mate)

    mate = jax.lax.fori_loop(0, rounds, handshake, jnp.full(n, -1, jnp.int32))
    matched = mate >= 0
    root = jnp.where(matched, jnp.minimum(rows, mate), rows)
    join = best(edge & matched[cols])  # a leftover joins its strongest matched neighbour
    root = jnp.where(~matched & (join >= 0), root[jnp.maximum(join, 0)], root)
    orphan = ~matched & (join < 0)  # no matched neighbour: pair by index
    rank = jnp.cumsum(orphan) - 1
    orphans = jnp.nonzero(orphan, size=n, fill_value=0)[0].astype(jnp.int32)
    root = jnp.where(orphan, orphans[(rank // 2) * 2], root)
    return (jnp.cumsum(root == rows) - 1).astype(jnp.int32)[root]


def _compress(I, J, v, n_c: int, width: int):
    """Sum duplicate ``(I, J)`` entries and keep the ``width`` largest ``|sums|`` per row.

    Returns ``(dest [E], cols [n_c, width])``: the flat slot of every entry in the storage
    ``[n_c * width]`` off-diagonal values ``+ [n_c]`` diagonal (entries with ``I == J``, zero
    ``v`` or not kept go to the diagonal of row ``I``), and the kept columns (padding: the row).
    """
    E = I.shape[0]
    off = (I != J) & (v != 0)
    key = jnp.where(off, I, n_c)
    ks, js, perm = jax.lax.sort((key, J, jnp.arange(E, dtype=jnp.int32)), num_keys=2)
    start = jnp.concatenate([jnp.ones(1, bool), (ks[1:] != ks[:-1]) | (js[1:] != js[:-1])])
    run = (jnp.cumsum(start) - 1).astype(jnp.int32)  # run (distinct coarse entry) per entry
    run_val = jax.ops.segment_sum(v[perm], run, E)
    run_I = jnp.full(E, n_c, jnp.int32).at[run].set(ks)
    run_J = jnp.zeros(E, jnp.int32).at[run].set(js)
    # rank the runs of a row by decreasing |value|
    pos = jnp.arange(E, dtype=jnp.int32)
    rI, _, ridx = jax.lax.sort((run_I, -jnp.abs(run_val), pos), num_keys=2)
    new_row = jnp.concatenate([jnp.ones(1, bool), rI[1:] != rI[:-1]])
    rank = jnp.zeros(E, jnp.int32).at[ridx].set(pos - jax.lax.cummax(jnp.where(new_row, pos, 0)))
    keep = (run_I < n_c) & (rank < width)
    run_dest = jnp.where(keep, run_I * width + rank, n_c * width + jnp.minimum(run_I, n_c - 1))
    dest_sorted = jnp.where(off[perm], run_dest[run], n_c * width + I[perm])
    dest = jnp.zeros(E, jnp.int32).at[perm].set(dest_sorted)
    self_cols = jnp.repeat(jnp.arange(n_c, dtype=jnp.int32), width)
    cols = self_cols.at[jnp.where(keep, run_dest, n_c * width)].set(run_J, mode="drop")
    return dest, cols.reshape(n_c, width)


def _scatter(dest, v, n_c: int, width: int):
    out = jnp.zeros(n_c * width + n_c, v.dtype).at[dest].add(v)
    return out[: n_c * width].reshape(n_c, width), out[n_c * width :]


def symmetric_strength(cols, vals, width: int):
    """``(cols_s, s) [n, width]``: the largest entries of ``|A| + |A|^T`` off the diagonal.

    Matching needs couplings both ends agree on; a directed chain (a deterministic policy)
    has ``a_ij != 0`` where ``a_ji = 0``.
    """
    n, w = cols.shape
    rows = jnp.repeat(jnp.arange(n, dtype=jnp.int32), w)
    c, a = cols.ravel(), jnp.abs(vals.ravel())
    dest, cols_s = _compress(jnp.concatenate([rows, c]), jnp.concatenate([c, rows]),
                             jnp.concatenate([a, a]), n, width)  # fmt: skip
    s, _ = _scatter(dest, jnp.concatenate([a, a]), n, width)
    return cols_s, s


def galerkin_pattern(cols, vals, diag, agg, n_c: int, width: int):
    """The coarse operator ``R A R^T`` of aggregates ``agg`` with ``width`` entries per row.

    ``cols, vals [n, w]`` and ``diag [n]``: the level (``vals`` may repeat a column or hold the
    diagonal). Returns ``(level, vals_c [n_c, width], diag_c [n_c])``: the :class:`AMGLevel`
    (its ``dest`` puts every entry, ELL entries first, then the diagonal, into the flat coarse
    storage) and the coarse operator of these values. Per coarse row the ``width`` largest
    ``|values|`` are kept, the rest lumped onto the diagonal (row sums are kept).
    """
    n, w = cols.shape
    I = jnp.concatenate([jnp.repeat(agg, w), agg])
    J = jnp.concatenate([agg[cols].ravel(), agg])
    dest, cols_c = _compress(I, J, jnp.concatenate([vals.ravel(), diag]), n_c, width)
    empty = jax.ops.segment_sum(jnp.ones(n, jnp.int32), agg, n_c) == 0
    level = AMGLevel(agg, dest, cols_c, empty)
    vals_c, diag_c = coarse_values(level, vals, diag, n_c, width)
    return level, vals_c, diag_c


def coarse_values(level: AMGLevel, vals, diag, n_c: int, width: int):
    """``(vals_c [n_c, width], diag_c [n_c])``: the next level's operator from this one's."""
    vals_c, diag_c = _scatter(level.dest, jnp.concatenate([vals.ravel(), diag]), n_c, width)
    return vals_c, diag_c + level.empty.astype(diag_c.dtype)


def level_sizes(num_states: int, coarse_size: int = 64) -> tuple[int, ...]:
    """Static node counts of the levels, finest first (two halving passes per level)."""
    sizes = [num_states]
    while sizes[-1] > coarse_size:
        sizes.append(((sizes[-1] + 1) // 2 + 1) // 2)
    return tuple(sizes)


def build_hierarchy(model: Model, options: AMGOptions, policy: jax.Array | None = None):
    """The hierarchy of ``model`` (traceable; sizes are static) -> :class:`AMGHierarchy`.

    Aggregates come from the operator of ``policy`` (default: the uniform random policy,
    whose pattern contains every policy's); coarse operators of any policy can then be formed
    on it (:func:`amg_operators`). Public entry point: :func:`jaxrl.dp.amg_setup`.
    """
    S, A = model.num_states, model.num_actions
    if policy is None:
        policy = jnp.full((S, A), 1.0 / A, _model_probs(model).dtype)
    vals, diag = fine_entries(model, policy)
    cols = model_pattern(model).reshape(S, -1)
    sizes = level_sizes(S, options.coarse_size)
    levels = []
    w, rounds = options.width, options.rounds
    for n_c in sizes[1:]:
        half = (cols.shape[0] + 1) // 2
        agg1 = pairwise_aggregates(*symmetric_strength(cols, vals, w), rounds)
        mid, mid_vals, _ = galerkin_pattern(cols, vals, diag, agg1, half, w)
        agg2 = pairwise_aggregates(*symmetric_strength(mid.cols, mid_vals, w), rounds)
        level, vals, diag = galerkin_pattern(cols, vals, diag, agg2[agg1], n_c, w)
        levels.append(level)
        cols = level.cols
    return AMGHierarchy(tuple(levels))


@partial(jax.jit, static_argnames=("options",))
def _amg_setup(model, options):
    return build_hierarchy(model, options)


def amg_setup(model: Model, options: AMGOptions | None = None) -> AMGHierarchy:
    """The AMG hierarchy of ``model`` for :func:`jaxrl.dp.inexact_policy_iteration`
    (``preconditioner="amg", hierarchy=...``) and :func:`jaxrl.dp.policy_evaluation_amg`.

    One jitted program, ``O(S A K log(S A K))`` work (sorts), policy-independent: build it
    once per model (or per batch of models sharing ``gamma`` and the pattern, under ``vmap``)
    and reuse it for every policy.
    """
    check_model(model)
    options = AMGOptions() if options is None else options
    if not isinstance(options, AMGOptions):
        raise ValueError(f"options must be an AMGOptions, got {type(options).__name__}")
    return _amg_setup(model, options)


def amg_operators(hierarchy: AMGHierarchy, model: Model, policy: jax.Array) -> AMGOperators:
    """The coarse operators of ``policy`` (``[S]`` actions or ``[S, A]`` probabilities)."""
    vals, diag = fine_entries(model, policy)
    nxt = model_pattern(model).reshape(model.num_states, -1)
    rows = jnp.arange(model.num_states)
    diag0 = diag + jnp.sum(jnp.where(nxt == rows[:, None], vals, 0.0), axis=1)
    out_vals, out_diag = [], []
    for level in hierarchy.levels:
        n_c, width = level.cols.shape
        vals, diag = coarse_values(level, vals, diag, n_c, width)
        out_vals.append(vals)
        out_diag.append(diag)
    cols = hierarchy.levels[-1].cols if hierarchy.levels else nxt  # S <= coarse_size: direct
    n = cols.shape[0]
    dense = jnp.zeros((n, n), diag.dtype).at[jnp.arange(n)[:, None], cols].add(vals)
    dense = dense + jnp.diag(diag)
    return AMGOperators(diag0, tuple(out_vals), tuple(out_diag), jnp.linalg.inv(dense))


def _ell_apply(cols, vals, diag, x):
    return diag * x + jnp.sum(vals * x[cols], axis=-1)


def amg_cycle(
    hierarchy: AMGHierarchy, ops: AMGOperators, matvec, b: jax.Array, options: AMGOptions
) -> jax.Array:
    """One V-cycle for ``A x = b`` from ``x = 0`` -> ``[S]`` (a linear preconditioner).

    ``matvec``: the finest operator ``A`` (the solver's own). Each level: ``options.sweeps``
    damped-Jacobi sweeps (weight ``omega``), the coarse correction scaled by
    ``overcorrection`` (piecewise-constant aggregation under-estimates smooth errors, Vanek,
    Mandel & Brezina 1996), the same sweeps again.
    """
    levels = hierarchy.levels
    L = len(levels)
    omega, alpha = options.omega, options.overcorrection

    def smooth(apply, d, rhs, x):
        for _ in range(options.sweeps):
            x = x + omega * (rhs - apply(x)) / d
        return x

    def cycle(l, rhs):
        if l == L:
            return jnp.matmul(ops.coarse_inverse, rhs, precision=HIGHEST)
        if l == 0:
            apply, d = matvec, ops.diag0
        else:
            prev = levels[l - 1]
            apply = lambda x: _ell_apply(prev.cols, ops.vals[l - 1], ops.diag[l - 1], x)  # noqa: E731
            d = ops.diag[l - 1]
        x = smooth(apply, d, rhs, jnp.zeros_like(rhs))
        n_c = levels[l].cols.shape[0]
        rc = jax.ops.segment_sum(rhs - apply(x), levels[l].agg, n_c)
        x = x + alpha * cycle(l + 1, rc)[levels[l].agg]
        return smooth(apply, d, rhs, x)

    return cycle(0, b)


__all__ = [
    "AMGHierarchy",
    "AMGLevel",
    "AMGOperators",
    "AMGOptions",
    "amg_cycle",
    "amg_operators",
    "amg_setup",
    "build_hierarchy",
    "coarse_values",
    "fine_entries",
    "galerkin_pattern",
    "level_sizes",
    "model_pattern",
    "pairwise_aggregates",
]
