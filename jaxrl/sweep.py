"""Seed x hyperparameter sweeps as one XLA program.

A sweep runs ``fn(key, hparams) -> pytree`` for every (grid point, seed) pair. The pairs are
flattened onto one batch axis, run as ``jit(vmap(fn))``, split into chunks when the batch does
not fit device memory, and sharded over all devices (``jax.sharding``) when there are several.

Keys: run ``(point, seed k)`` uses ``fold_in(key(base_seed), k)`` whatever the point, chunk,
or device count (common random numbers across configurations), so seed ``k`` in any batch or
chunk gives the result of seed ``k`` trained alone.

Typical use with a learner's config::

    fn = config_fn(lambda cfg: make_train(env, params, cfg), base_config)
    result = run_sweep(fn, grid={"alpha": [0.1, 0.5], "epsilon": [0.05, 0.1]}, num_seeds=100)
    result.values["episode_returns"]  # [2, 2, 100, E]  axes ("alpha", "epsilon", "seed", ...)
    summary = result.aggregate(lambda out: out.episode_returns[..., -100:].mean(-1))
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxrl.stats import Aggregate, aggregate

SweepFn = Callable[[jax.Array, dict[str, jax.Array]], Any]

BATCH_AXIS = "batch"


def config_fn(make_trainer: Callable[[Any], Callable], base_config: Any) -> SweepFn:
    """Turn ``config -> Trainer`` into a sweep function over the config's numeric fields.

    The returned function validates nothing itself (tracers skip checks); :func:`run_sweep`
    validates every grid point concretely first through :func:`validate_grid`.
    """

    def fn(key: jax.Array, hparams: dict[str, jax.Array]) -> Any:
        return make_trainer(dataclasses.replace(base_config, **hparams))(key)

    fn.base_config = base_config  # type: ignore[attr-defined]
    return fn


def validate_grid(base_config: Any, grid: Mapping[str, Sequence[float]]) -> None:
    """Build the config at every grid point with Python values, so its checks run before tracing."""
    fields = {f.name for f in dataclasses.fields(base_config)}
    for name in grid:
        if name not in fields:
            raise ValueError(
                f"Sweep grid field {name!r} is not a field of {type(base_config).__name__}; "
                f"fields: {', '.join(sorted(fields))}"
            )
        value = getattr(base_config, name)
        if isinstance(value, (bool, str)) or not isinstance(value, (int, float, type(None))):
            raise ValueError(
                f"Sweep grid field {name!r} must be numeric, but the config has {value!r}"
            )
    for point in _points(grid):
        dataclasses.replace(base_config, **point)


def _points(grid: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    names = list(grid)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid.values())]


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """The flattened (point, seed) batch and how it is cut into chunks."""

    grid: dict[str, tuple[float, ...]]
    num_seeds: int
    base_seed: int
    chunk_size: int

    @property
    def num_points(self) -> int:
        return math.prod(len(v) for v in self.grid.values())

    @property
    def total(self) -> int:
        return self.num_points * self.num_seeds

    @property
    def num_chunks(self) -> int:
        return -(-self.total // self.chunk_size)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.grid.values()) + (self.num_seeds,)

    @property
    def axes(self) -> tuple[str, ...]:
        return (*self.grid, "seed")

    def flat_inputs(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Seed indices ``[total]`` and hyperparameter values ``{name: [total]}`` (point-major)."""
        points = _points(self.grid)
        seeds = np.tile(np.arange(self.num_seeds, dtype=np.int32), len(points))
        hparams = {}
        for name in self.grid:
            per_point = np.asarray([p[name] for p in points])
            dtype = np.int32 if np.issubdtype(per_point.dtype, np.integer) else np.float32
            hparams[name] = np.repeat(per_point.astype(dtype), self.num_seeds)
        return seeds, hparams

    def chunk_slices(self) -> Iterator[tuple[int, slice]]:
        for c in range(self.num_chunks):
            yield c, slice(c * self.chunk_size, min((c + 1) * self.chunk_size, self.total))


@dataclasses.dataclass
class SweepResult:
    """Outputs with named axes: every leaf has shape ``[*grid sizes, num_seeds, ...]``."""

    values: Any
    axes: tuple[str, ...]
    coords: dict[str, np.ndarray]

    def aggregate(self, metric: Callable[[Any], np.ndarray] | None = None) -> Aggregate:
        """Aggregate ``metric(values)`` (default: ``values`` itself, an array) over seeds."""
        x = np.asarray(self.values if metric is None else metric(self.values))
        return aggregate(x, axis=self.axes.index("seed"))

    def select(self, **point: float) -> Any:
        """The outputs of one grid point: leaves ``[num_seeds, ...]``."""
        index = tuple(
            int(np.argmin(np.abs(self.coords[name] - point[name]))) for name in self.axes[:-1]
        )
        return jax.tree.map(lambda x: x[index], self.values)


def _mesh(devices: Sequence[jax.Device] | None) -> Mesh:
    devices = list(jax.devices() if devices is None else devices)
    return Mesh(np.asarray(devices), (BATCH_AXIS,))


def _round_up(n: int, multiple: int) -> int:
    return -(-n // multiple) * multiple


def _bytes_per_run(batched: Callable, example: tuple) -> int:
    """Device bytes per run, from XLA's memory analysis of a small batch (fallback: outputs x 4)."""
    b = example[0].shape[0]
    try:
        stats = batched.lower(*example).compile().memory_analysis()
        total = stats.temp_size_in_bytes + stats.output_size_in_bytes + stats.argument_size_in_bytes
        if total > 0:
            return max(1, total // b)
    except Exception:  # memory analysis is not available on every backend
        pass
    out = jax.eval_shape(batched, *example)
    nbytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(out))
    return max(1, 4 * nbytes // b)


def _device_memory(device: jax.Device) -> int:
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except ImportError:
        return 4 << 30


def _make_batched(fn: SweepFn, base_seed: int) -> Callable:
    def one(seed_index, hparams):
        key = jax.random.fold_in(jax.random.key(base_seed), seed_index)
        return fn(key, hparams)

    return jax.jit(jax.vmap(one))


def plan_sweep(
    fn: SweepFn,
    grid: Mapping[str, Sequence[float]] | None,
    num_seeds: int,
    base_seed: int = 0,
    chunk_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    memory_fraction: float = 0.5,
) -> SweepPlan:
    """Validate the grid and choose a chunk size (a multiple of the device count)."""
    grid = {k: tuple(v) for k, v in (grid or {}).items()}
    if num_seeds < 1:
        raise ValueError(f"num_seeds must be >= 1, got {num_seeds}")
    for name, values in grid.items():
        if not values:
            raise ValueError(f"Sweep grid field {name!r} has no values")
    base_config = getattr(fn, "base_config", None)
    if base_config is not None:
        validate_grid(base_config, grid)
    n_dev = len(_mesh(devices).devices.ravel())
    plan = SweepPlan(grid, num_seeds, base_seed, chunk_size=1)
    if chunk_size is None:
        seeds, hparams = plan.flat_inputs()
        example = (
            jnp.asarray(seeds[:n_dev]),
            {k: jnp.asarray(v[:n_dev]) for k, v in hparams.items()},
        )
        per_run = _bytes_per_run(_make_batched(fn, base_seed), example)
        dev = _mesh(devices).devices.ravel()[0]
        fit = int(memory_fraction * _device_memory(dev) * n_dev // per_run)
        chunk_size = max(1, min(plan.total, fit))
    elif chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    chunk_size = _round_up(min(chunk_size, _round_up(plan.total, n_dev)), n_dev)
    return dataclasses.replace(plan, chunk_size=chunk_size)


def run_chunk(
    fn: SweepFn,
    plan: SweepPlan,
    chunk: int,
    devices: Sequence[jax.Device] | None = None,
    _batched: Callable | None = None,
) -> Any:
    """Run one chunk (padded to ``plan.chunk_size`` so every chunk shares one compilation)."""
    seeds, hparams = plan.flat_inputs()
    sl = dict(plan.chunk_slices())[chunk]
    n = sl.stop - sl.start
    pad = np.concatenate([np.arange(sl.start, sl.stop), np.full(plan.chunk_size - n, sl.start)])
    mesh = _mesh(devices)
    sharding = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))
    put = lambda x: jax.device_put(jnp.asarray(x[pad]), sharding)  # noqa: E731
    batched = _batched or _make_batched(fn, plan.base_seed)
    out = batched(put(seeds), {k: put(v) for k, v in hparams.items()})
    return jax.tree.map(lambda x: np.asarray(x)[:n], out)


def run_sweep(
    fn: SweepFn,
    grid: Mapping[str, Sequence[float]] | None = None,
    num_seeds: int = 1,
    base_seed: int = 0,
    chunk_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    completed: Mapping[int, Any] | None = None,
    on_chunk: Callable[[int, Any], None] | None = None,
) -> SweepResult:
    """Run the full ``grid x seeds`` product; see the module docstring.

    Args:
      fn: ``fn(key, hparams) -> pytree`` (e.g. from :func:`config_fn`).
      grid: ``{field: values}`` of numeric hyperparameters (empty: seeds only).
      num_seeds: seeds per grid point; seed ``k`` uses ``fold_in(key(base_seed), k)``.
      chunk_size: runs per jitted call (rounded up to a multiple of the device count);
        ``None`` picks the largest that fits half the free device memory.
      devices: devices to shard the batch over (default: all).
      completed: outputs of chunks already done (e.g. loaded from disk): not rerun.
      on_chunk: called with ``(chunk_index, outputs)`` after each chunk (e.g. to save it).
    """
    plan = plan_sweep(fn, grid, num_seeds, base_seed, chunk_size, devices)
    batched = _make_batched(fn, base_seed)
    done = dict(completed or {})
    for c, _ in plan.chunk_slices():
        if c not in done:
            done[c] = run_chunk(fn, plan, c, devices, batched)
            if on_chunk is not None:
                on_chunk(c, done[c])
    flat = jax.tree.map(lambda *xs: np.concatenate(xs), *[done[c] for c in range(plan.num_chunks)])
    values = jax.tree.map(lambda x: x.reshape(plan.shape + x.shape[1:]), flat)
    coords = {name: np.asarray(v) for name, v in plan.grid.items()}
    coords["seed"] = np.arange(num_seeds)
    return SweepResult(values=values, axes=plan.axes, coords=coords)


__all__ = [
    "SweepPlan",
    "SweepResult",
    "config_fn",
    "plan_sweep",
    "run_chunk",
    "run_sweep",
    "validate_grid",
]
