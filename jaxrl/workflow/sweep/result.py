"""Sweep outputs on the host: named axes, exact selection, padding across groups, divergence.

Groups of a structural sweep may return leaves of different shapes (per-update metrics
``[num_updates]`` when ``num_envs`` changes the number of updates, parameters when
``hidden_sizes`` changes). :func:`assemble` pads each leaf to the elementwise-maximum shape
over groups with NaN (floats), 0 (ints, and key data) or False (bools); ``SweepResult.mask``
holds, for every leaf, a bool array of the leaf's shape that is True on real entries (a
broadcast view of ``True`` where nothing was padded). Per-update metrics are padded at the end
of the update axis (not resampled): update ``i`` of every run is its ``i``-th update.
Groups whose outputs differ in tree structure (e.g. ``hidden_sizes`` of different depth)
cannot be assembled into one tree (``ValueError``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from jaxrl.workflow.stats import Aggregate, aggregate
from jaxrl.workflow.sweep.grid import SweepPlan


def to_host(x: Any) -> np.ndarray:
    """A (possibly multi-process) array as a NumPy array holding every process's shards.

    Typed PRNG key arrays come back as their ``jax.random.key_data`` (uint32, one trailing
    axis of key words, ``[..., 2]`` for threefry); ``jax.random.wrap_key_data`` turns them back
    into keys."""
    if isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
        x = jax.random.key_data(x)
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)


class ChunkOutput(NamedTuple):
    """One chunk's host outputs, real runs only (``num_valid`` rows)."""

    values: Any  # pytree, leaves [num_valid, ...]
    diverged: np.ndarray | None  # [num_valid] bool; None when the sweep cannot tell


def _pad_value(dtype: np.dtype) -> Any:
    if np.issubdtype(dtype, np.inexact):
        return np.nan
    if dtype == np.bool_:
        return False
    return 0


def _scatter(plan: SweepPlan, chunks: list[tuple[np.ndarray, np.ndarray]]) -> tuple:
    """Leaves ``[(runs, leaf [n, ...])]`` of every chunk -> ``(values, mask)`` ``[total, ...]``
    (``mask`` None where nothing was padded)."""
    shapes = [leaf.shape[1:] for _, leaf in chunks]
    if len({len(s) for s in shapes}) != 1:
        raise ValueError(f"Sweep outputs have different ranks across groups: {shapes}")
    full = tuple(max(d) for d in zip(*shapes, strict=True))
    dtype = np.result_type(*[leaf.dtype for _, leaf in chunks])
    ragged = any(s != full for s in shapes)
    if not ragged and np.array_equal(plan.order, np.arange(plan.total)):
        return np.concatenate([leaf for _, leaf in chunks]).astype(dtype, copy=False), None
    out = np.full((plan.total, *full), _pad_value(dtype), dtype)
    mask = np.zeros((plan.total, *full), bool) if ragged else None
    for runs, leaf in chunks:
        index = (runs, *(slice(0, d) for d in leaf.shape[1:]))
        out[index] = leaf
        if ragged:
            mask[index] = True
    return out, mask


def assemble(plan: SweepPlan, outputs: Mapping[int, Any]) -> SweepResult:
    """Every chunk's outputs (``ChunkOutput``, or a plain pytree with leaves ``[num_valid, ...]``)
    as one :class:`SweepResult` over the full grid, point-major (padded as the module says)."""
    missing = [c for c in range(plan.num_chunks) if c not in outputs]
    if missing:
        raise ValueError(f"Outputs of chunks {missing} are missing")
    outs = [outputs[c] for c in range(plan.num_chunks)]
    values = [o.values if isinstance(o, ChunkOutput) else o for o in outs]
    flags = [o.diverged if isinstance(o, ChunkOutput) else None for o in outs]
    leaves, treedefs = zip(*(jax.tree.flatten(v) for v in values), strict=True)
    if len(set(treedefs)) != 1:
        by_group = {plan.group_of_chunk(c): t for c, t in enumerate(treedefs)}
        raise ValueError(
            "Sweep outputs differ in structure between groups, so they cannot be padded into "
            f"one tree: {by_group}"
        )
    runs = [plan.chunk_runs(c) for c in range(plan.num_chunks)]
    merged = [
        _scatter(plan, [(r, np.asarray(ls[i])) for r, ls in zip(runs, leaves, strict=True)])
        for i in range(len(leaves[0]))
    ]
    shape = lambda x: x.reshape(plan.shape + x.shape[1:])  # noqa: E731
    tree = treedefs[0]
    diverged = None
    if all(f is not None for f in flags):
        diverged = shape(_scatter(plan, list(zip(runs, flags, strict=True)))[0].astype(bool))
    coords = {name: _coords(v) for name, v in plan.grid.items()}
    coords["seed"] = np.arange(plan.num_seeds)
    return SweepResult(
        values=jax.tree.unflatten(tree, [shape(v) for v, _ in merged]),
        axes=plan.axes,
        coords=coords,
        mask=jax.tree.unflatten(tree, [_mask(shape(v), m, shape) for v, m in merged]),
        diverged=diverged,
    )


def _mask(values: np.ndarray, mask: np.ndarray | None, shape: Callable) -> np.ndarray:
    """The leaf's mask: a read-only broadcast of True (no memory) where nothing was padded."""
    return np.broadcast_to(True, values.shape) if mask is None else shape(mask)


def _coords(values: tuple) -> np.ndarray:
    if all(np.ndim(v) == 0 for v in values):
        return np.asarray(values)
    out = np.empty(len(values), object)  # tuples (e.g. hidden_sizes) stay whole
    out[:] = list(values)
    return out


def _matches(coord: Any, value: Any, rtol: float = 1e-9) -> bool:
    if isinstance(coord, (float, int, np.number)) and isinstance(value, (float, int, np.number)):
        if isinstance(coord, (bool, np.bool_)) != isinstance(value, (bool, np.bool_)):
            return False
        return math.isclose(float(coord), float(value), rel_tol=rtol, abs_tol=0.0)
    if isinstance(value, list):
        value = tuple(value)
    if isinstance(coord, tuple) or isinstance(value, tuple):
        return isinstance(coord, tuple) and isinstance(value, tuple) and coord == value
    return bool(coord == value)


@dataclasses.dataclass
class SweepResult:
    """Outputs with named axes: every leaf has shape ``[*grid sizes, num_seeds, ...]``.

    ``mask``: a tree like ``values`` of bool arrays, True on real entries, False on padding
    (see the module docstring). ``diverged``: ``[*grid sizes, num_seeds]`` bool, True for a
    run with a non-finite loss or parameter at any update; ``None`` when the sweep function
    is not a :func:`~jaxrl.workflow.sweep.config_fn` of a Trainer.
    """

    values: Any
    axes: tuple[str, ...]
    coords: dict[str, np.ndarray]
    mask: Any = None
    diverged: np.ndarray | None = None

    def aggregate(
        self, metric: Callable[[Any], np.ndarray] | None = None, include_diverged: bool = False
    ) -> Aggregate:
        """Aggregate ``metric(values)`` (default: ``values`` itself, an array) over seeds.

        Diverged runs are left out unless ``include_diverged``; ``num_diverged`` counts them."""
        x = np.asarray(self.values if metric is None else metric(self.values), np.float64)
        axis = self.axes.index("seed")
        excluded = None
        if self.diverged is not None and not include_diverged:
            excluded = self.diverged.reshape(self.diverged.shape + (1,) * (x.ndim - axis - 1))
        return aggregate(x, axis=axis, diverged=excluded)

    def index(self, **point: Any) -> tuple[int, ...]:
        """The grid index of ``point`` (every grid field, exact match; see :meth:`select`)."""
        names = self.axes[:-1]
        unknown = sorted(set(point) - set(names))
        if unknown:
            raise ValueError(f"Unknown sweep field(s) {unknown}; the grid's fields: {list(names)}")
        missing = [n for n in names if n not in point]
        if missing:
            raise ValueError(f"select() needs a value for every grid field; missing {missing}")
        index = []
        for name in names:
            hits = [i for i, c in enumerate(self.coords[name]) if _matches(c, point[name])]
            if not hits:
                raise ValueError(
                    f"{name}={point[name]!r} is not on the grid; its values: "
                    f"{list(self.coords[name].tolist())}"
                )
            index.append(hits[0])
        return tuple(index)

    def select(self, **point: Any) -> Any:
        """The outputs of one grid point: leaves ``[num_seeds, ...]``. Every grid field must be
        given and match a grid value exactly (floats: relative tolerance 1e-9), else
        ``ValueError`` listing the fields or values."""
        index = self.index(**point)
        return jax.tree.map(lambda x: x[index], self.values)


__all__ = ["ChunkOutput", "SweepResult", "assemble", "to_host"]
