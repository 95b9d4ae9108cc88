"""Sweep grids: numeric vs structural fields, validation, and the (point, seed) batch plan.

A grid field is **numeric** when the config declares it a float (``learning_rate: float``,
``init_log_std: float | None``; the rule is :func:`jaxrl.config.is_numeric_field`): its values
are cast to float32 and vmapped, and so are the base config's other numeric fields
(:attr:`SweepPlan.constants`, one value for every run), so no numeric value is a constant of
a compiled program. Every other field (ints such as ``num_envs``, bools, strings, tuples such
as ``hidden_sizes``) is **structural**: it changes shapes or Python control flow, so each
combination of structural values (a *group*) gets its own compiled program with those values
as Python constants.
Without a config (a plain ``fn(key, hparams)``), a field is numeric when its values are
numbers and at least one is a float.

Runs are numbered point-major over the full grid (``run = point * num_seeds + seed``). Each
group's runs are cut into chunks of ``chunk_size``; chunks are numbered globally, group 0's
first, so a chunk never holds two groups. When a structural field is not the first grid field,
a group's runs are not contiguous: :meth:`SweepPlan.chunk_runs` gives each chunk's flat run
indices, and :meth:`SweepPlan.chunk_slices` gives positions in the execution order
:attr:`SweepPlan.order` (the concatenation of every chunk's runs; the identity with one group).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from jaxrl.config import is_numeric_field

Grid = Mapping[str, Sequence[Any]]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _check_structural_value(name: str, default: Any, v: Any) -> Any:
    """``v`` as the type of the config's ``default`` (lists become tuples), or ValueError."""
    kind = type(default)
    if default is None:
        return tuple(v) if isinstance(v, list) else v
    if isinstance(default, bool):
        ok = isinstance(v, (bool, np.bool_))
        v = bool(v) if ok else v
    elif isinstance(default, int):
        ok = isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
        v = int(v) if ok else v
    elif isinstance(default, tuple):
        ok = isinstance(v, (tuple, list))
        v = tuple(v) if ok else v
    else:
        ok = isinstance(v, kind)
    if not ok:
        raise ValueError(
            f"Sweep grid field {name!r} must be {kind.__name__} (structural: the config holds "
            f"{default!r}), got {v!r} ({type(v).__name__})"
        )
    return v


def normalize_grid(base_config: Any | None, grid: Grid | None) -> dict[str, tuple[Any, ...]]:
    """``{field: values}`` with numeric values as floats and structural ones checked against
    the config's types (lists -> tuples); raises ``ValueError`` naming the bad field."""
    grid = dict(grid or {})
    fields = None if base_config is None else {f.name for f in dataclasses.fields(base_config)}
    out = {}
    for name, values in grid.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray):
            raise ValueError(f"Sweep grid field {name!r} needs a list of values, got {values!r}")
        values = tuple(values.tolist() if isinstance(values, np.ndarray) else values)
        if not values:
            raise ValueError(f"Sweep grid field {name!r} has no values")
        if fields is not None and name not in fields:
            raise ValueError(
                f"Sweep grid field {name!r} is not a field of {type(base_config).__name__}; "
                f"fields: {', '.join(sorted(fields))}"
            )
        if is_numeric_field(base_config, name, values):
            bad = [v for v in values if not _is_number(v)]
            if bad:
                raise ValueError(
                    f"Sweep grid field {name!r} is numeric (float); got non-numbers {bad!r}"
                )
            values = tuple(float(v) for v in values)
        elif base_config is not None:
            default = getattr(base_config, name)
            values = tuple(_check_structural_value(name, default, v) for v in values)
        else:
            values = tuple(tuple(v) if isinstance(v, list) else v for v in values)
        try:
            hash(values)
        except TypeError:
            raise ValueError(f"Sweep grid field {name!r}: values must be hashable") from None
        out[name] = values
    return out


def structural_fields(base_config: Any | None, grid: Grid) -> tuple[str, ...]:
    return tuple(n for n, vs in grid.items() if not is_numeric_field(base_config, n, vs))


def validate_grid(base_config: Any, grid: Grid) -> None:
    """Check every field and value (see :func:`normalize_grid`), then build the config at every
    grid point with Python values, so its own checks run before anything is traced."""
    grid = normalize_grid(base_config, grid)
    for point in points(grid):
        dataclasses.replace(base_config, **point)


def points(grid: Grid) -> list[dict[str, Any]]:
    """Every grid point, point-major (the last field varies fastest)."""
    names = list(grid)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid.values())]


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """The flattened (point, seed) batch, its structural groups, and its chunks."""

    grid: dict[str, tuple[Any, ...]]
    num_seeds: int
    base_seed: int
    chunk_size: int
    structural: tuple[str, ...] = ()  # structural grid fields (one program per combination)
    # The base config's other numeric fields and their values: every run receives them as
    # arguments too, so the compiled programs do not depend on them.
    constants: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def num_points(self) -> int:
        return math.prod(len(v) for v in self.grid.values())

    @property
    def total(self) -> int:
        return self.num_points * self.num_seeds

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.grid.values()) + (self.num_seeds,)

    @property
    def axes(self) -> tuple[str, ...]:
        return (*self.grid, "seed")

    @property
    def numeric(self) -> tuple[str, ...]:
        return tuple(n for n in self.grid if n not in self.structural)

    @property
    def arguments(self) -> tuple[str, ...]:
        """Every numeric hyperparameter a run receives: :attr:`numeric`, then
        :attr:`constants`."""
        return self.numeric + tuple(self.constants)

    def group_point(self, group: int) -> dict[str, Any]:
        """The first grid point of ``group`` (the concrete values its Trainer is built on)."""
        return points(self.grid)[int(np.flatnonzero(self.point_group == group)[0])]

    @functools.cached_property
    def groups(self) -> list[dict[str, Any]]:
        """Structural values of each group (one ``{}`` group when nothing is structural)."""
        return points({n: self.grid[n] for n in self.structural})

    @functools.cached_property
    def point_group(self) -> np.ndarray:
        """Group index of every grid point ``[num_points]``."""
        index = np.indices(self.shape[:-1]).reshape(
            len(self.grid), self.num_points
        )  # [fields, points]
        rows = [list(self.grid).index(n) for n in self.structural]
        sizes = [len(self.grid[n]) for n in self.structural]
        if not rows:
            return np.zeros(self.num_points, np.int64)
        return np.ravel_multi_index(tuple(index[rows]), sizes).astype(np.int64)

    def group_runs(self, group: int) -> np.ndarray:
        """Flat run indices of ``group``, ascending ``[points_in_group * num_seeds]``."""
        pts = np.flatnonzero(self.point_group == group)
        return (pts[:, None] * self.num_seeds + np.arange(self.num_seeds)).ravel()

    @functools.cached_property
    def _chunks(self) -> list[tuple[int, np.ndarray]]:
        table = []
        for g in range(len(self.groups)):
            runs = self.group_runs(g)
            for i in range(0, len(runs), self.chunk_size):
                table.append((g, runs[i : i + self.chunk_size]))
        return table

    @property
    def num_chunks(self) -> int:
        return len(self._chunks)

    @property
    def max_group_runs(self) -> int:
        return max(len(self.group_runs(g)) for g in range(len(self.groups)))

    def chunk_runs(self, chunk: int) -> np.ndarray:
        """Flat (point-major) run indices of ``chunk``'s real runs ``[num_valid]``."""
        return self._chunks[chunk][1]

    def group_of_chunk(self, chunk: int) -> int:
        return self._chunks[chunk][0]

    @functools.cached_property
    def order(self) -> np.ndarray:
        """Execution order ``[total]``: every chunk's runs, chunk after chunk."""
        return np.concatenate([runs for _, runs in self._chunks])

    def chunk_slices(self) -> Iterator[tuple[int, slice]]:
        """``(chunk, positions in `order`)``; with one group, positions are run indices."""
        start = 0
        for c, (_, runs) in enumerate(self._chunks):
            yield c, slice(start, start + len(runs))
            start += len(runs)

    def flat_inputs(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Seed indices ``[total]`` and numeric hyperparameters ``{name: [total]}`` float32
        (:attr:`arguments`), point-major (structural values are per group: :attr:`groups`)."""
        pts = points(self.grid)
        seeds = np.tile(np.arange(self.num_seeds, dtype=np.int32), len(pts))
        hparams = {
            name: np.repeat(np.asarray([p[name] for p in pts], np.float32), self.num_seeds)
            for name in self.numeric
        }
        for name, value in self.constants.items():
            hparams[name] = np.full(self.total, value, np.float32)
        return seeds, hparams


__all__ = [
    "SweepPlan",
    "is_numeric_field",
    "normalize_grid",
    "points",
    "structural_fields",
    "validate_grid",
]
