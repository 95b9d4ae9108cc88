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

:class:`SegmentedSweep` runs the same batch as a carry, ``K`` updates per jitted call (for
checkpoints, resume and progress reporting; ``jaxrl train`` is built on it)::

    seg = SegmentedSweep(make_trainer, base_config, grid, num_seeds=100)
    inputs = seg.inputs(chunk=0)
    carry = seg.init(inputs)
    carry, metrics = seg.run(carry, inputs, start=0, length=50)  # metrics [chunk_size, 50]
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import itertools
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, NamedTuple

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


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """Sharding of a batch's leading axis over ``devices`` (default: all, every process)."""
    return NamedSharding(_mesh(devices), PartitionSpec(BATCH_AXIS))


def put_global(x: np.ndarray, sharding: NamedSharding) -> jax.Array:
    """A host array (the same on every process) as a global array sharded on its leading axis."""
    x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])


def to_host(x: Any) -> np.ndarray:
    """A (possibly multi-process) array as a NumPy array holding every process's shards."""
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)


class ChunkInputs(NamedTuple):
    """The inputs of one chunk, padded to ``plan.chunk_size`` by repeating its first run."""

    seeds: jax.Array  # [chunk_size] int32 seed index k of each run
    hparams: dict[str, jax.Array]  # {name: [chunk_size]}
    valid: jax.Array  # [chunk_size] bool, False on padding
    num_valid: int  # real runs (the first num_valid entries)


def chunk_inputs(plan: SweepPlan, chunk: int, sharding: NamedSharding) -> ChunkInputs:
    """Seeds, hyperparameters and padding mask of ``chunk``, sharded over the batch axis."""
    seeds, hparams = plan.flat_inputs()
    sl = dict(plan.chunk_slices())[chunk]
    n = sl.stop - sl.start
    pad = np.concatenate([np.arange(sl.start, sl.stop), np.full(plan.chunk_size - n, sl.start)])
    valid = np.arange(plan.chunk_size) < n
    put = lambda x: put_global(x[pad], sharding)  # noqa: E731
    return ChunkInputs(
        put(seeds), {k: put(v) for k, v in hparams.items()}, put_global(valid, sharding), n
    )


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
        dev = next(
            d for d in _mesh(devices).devices.ravel() if d.process_index == jax.process_index()
        )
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
    seeds, hparams, _, n = chunk_inputs(plan, chunk, batch_sharding(devices))
    batched = _batched or _make_batched(fn, plan.base_seed)
    out = batched(seeds, hparams)
    return jax.tree.map(lambda x: to_host(x)[:n], out)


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


class _LRU:
    """A small least-recently-used map (``None`` keys are not stored)."""

    def __init__(self, size: int):
        self.size, self.items = size, collections.OrderedDict()

    def get(self, key):
        if key in self.items:
            self.items.move_to_end(key)
            return self.items[key]
        return None

    def put(self, key, value) -> None:
        if key is None:
            return
        self.items[key] = value
        while len(self.items) > self.size:
            self.items.popitem(last=False)


# Compiled programs without host callbacks, by content (HLO text, pytrees, sharding): building
# the same sweep again in this process (a resume, a benchmark, a notebook) compiles nothing.
# Programs with progress callbacks embed them, so they are not shared.
_EXECUTABLES = _LRU(32)

# (updates_done, mean env_steps per run, mean episode_return) -> None, called from the program.
ProgressFn = Callable[[Any, Any, Any], None]


def _batch_summary(metrics: dict[str, jax.Array], valid: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Mean ``env_steps`` and NaN-ignoring mean ``episode_return`` over the real runs ``[B]``."""
    w = valid.astype(jnp.float32)
    steps = metrics.get("env_steps", jnp.zeros_like(w)).astype(jnp.float32)
    steps = (w * steps).sum() / w.sum()
    ret = metrics.get("episode_return", jnp.full_like(w, jnp.nan)).astype(jnp.float32)
    ok = valid & ~jnp.isnan(ret)
    count = ok.sum()
    ret = jnp.where(count > 0, jnp.where(ok, ret, 0.0).sum() / jnp.maximum(count, 1), jnp.nan)
    return steps, ret


class SegmentedSweep:
    """A sweep's batch as one carry, trained ``K`` updates per jitted call.

    Same flattening, keys, chunks, padding and sharding as :func:`run_sweep`: the chunk's
    carry (every leaf ``[chunk_size, ...]``, sharded over the batch axis) comes from
    ``init``, ``run`` advances it by any number of updates (metrics ``[chunk_size, K]``), and
    ``finalize`` gives what ``jit(vmap(trainer))`` would have returned. Any segmentation gives
    the fused result (the :class:`~jaxrl.training.Trainer` contract), so the carry can be
    checkpointed between calls and resumed.

    The updates are a ``lax.scan`` *outside* the ``vmap`` over runs, so ``progress`` (called
    through ``jax.debug.callback`` under ``lax.cond`` every ``progress_interval`` updates and
    after the last) fires once per update for the whole batch, with batch means. Programs
    with host callbacks are never written to JAX's persistent compilation cache; with
    ``progress_interval=0`` (report from the host between calls) they are.

        seg = SegmentedSweep(make_trainer, config, grid, num_seeds=8)
        inputs = seg.inputs(chunk=0)
        carry = seg.init(inputs)
        carry, m1 = seg.run(carry, inputs, start=0, length=10)
        carry, m2 = seg.run(carry, inputs, start=10, length=seg.num_updates - 10)
    """

    def __init__(
        self,
        make_trainer: Callable[[Any], Any],
        base_config: Any,
        grid: Mapping[str, Sequence[float]] | None = None,
        num_seeds: int = 1,
        base_seed: int = 0,
        chunk_size: int | None = None,
        devices: Sequence[jax.Device] | None = None,
        progress: ProgressFn | None = None,
        progress_interval: int = 0,
    ):
        if progress_interval < 0:
            raise ValueError(f"progress_interval must be >= 0, got {progress_interval}")
        self.make_trainer = make_trainer
        self.base_config = base_config
        fn = config_fn(make_trainer, base_config)
        # chunk_size=None: start with the whole batch in one chunk; fit_chunk_size() shrinks it
        # from the memory analysis of the real program (no extra compilation when it fits).
        self._auto_chunk = chunk_size is None
        self._devices = devices
        self.plan = plan_sweep(fn, grid, num_seeds, base_seed, chunk_size or 1 << 62, devices)
        self.sharding = batch_sharding(devices)
        self.progress = progress
        self.progress_interval = progress_interval if progress is not None else 0
        counts = {
            make_trainer(dataclasses.replace(base_config, **p)).num_updates
            for p in _points(self.plan.grid)
        }
        if len(counts) != 1:
            raise ValueError(
                f"Every grid point must have the same num_updates, got {sorted(counts)}"
            )
        self.num_updates: int = counts.pop()
        self.lower_seconds: dict[str, float] = {}  # tracing + lowering, per program
        self.compile_seconds: dict[str, float] = {}  # XLA compilation (or cache load)
        self._compiled: dict[str, Any] = {}

    # -- the per-run pieces, vmapped over the batch ------------------------------------
    def _trainer(self, hparams: dict[str, jax.Array]) -> Any:
        return self.make_trainer(dataclasses.replace(self.base_config, **hparams))

    def _init(self, seeds: jax.Array, hparams: dict[str, jax.Array]) -> Any:
        def one(seed, h):
            return self._trainer(h).init(
                jax.random.fold_in(jax.random.key(self.plan.base_seed), seed)
            )

        return jax.vmap(one)(seeds, hparams)

    def _scan(self, carry, hparams, valid, start, length: int):
        update = jax.vmap(lambda c, h: self._trainer(h).update(c))
        interval, total = self.progress_interval, self.num_updates

        def body(c, i):
            c, m = update(c, hparams)
            if interval:
                done = i + 1
                fire = (done % interval == 0) | (done == total)

                def report():
                    jax.debug.callback(self.progress, done, *_batch_summary(m, valid))

                jax.lax.cond(fire, report, lambda: None)
            return c, m

        carry, metrics = jax.lax.scan(body, carry, start + jnp.arange(length, dtype=jnp.int32))
        return carry, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), metrics)

    def _fused(self, seeds, hparams, valid):
        return self._scan(
            self._init(seeds, hparams), hparams, valid, jnp.int32(0), self.num_updates
        )

    def _finalize(self, carry, metrics, hparams):
        return jax.vmap(lambda c, m, h: self._trainer(h).finalize(c, m))(carry, metrics, hparams)

    def _compile(self, name: str, fn: Callable, *args) -> Any:
        """Lower and compile ``fn`` for ``args`` (arrays or shapes) once per ``name``, timed."""
        if name not in self._compiled:
            jitted = jax.jit(fn, out_shardings=self.sharding)
            t0 = time.perf_counter()
            lowered = jitted.lower(*args)
            t1 = time.perf_counter()
            key = None
            if not self.progress_interval or not name.startswith(("segment", "fused")):
                text = f"{lowered.as_text()}{lowered.in_tree}{lowered.out_tree}{self.sharding}"
                key = hashlib.sha256(text.encode()).hexdigest()
            compiled = _EXECUTABLES.get(key) if key else None
            if compiled is None:
                compiled = lowered.compile()
                _EXECUTABLES.put(key, compiled)
            self._compiled[name] = compiled
            self.lower_seconds[name] = self.lower_seconds.get(name, 0.0) + t1 - t0
            self.compile_seconds[name] = (
                self.compile_seconds.get(name, 0.0) + time.perf_counter() - t1
            )
        return self._compiled[name]

    def _call(self, name: str, fn: Callable, *args):
        return self._compile(name, fn, *args)(*args)

    def _abstract_inputs(self) -> ChunkInputs:
        c, sh = self.plan.chunk_size, self.sharding
        _, hparams = self.plan.flat_inputs()
        spec = lambda dtype: jax.ShapeDtypeStruct((c,), dtype, sharding=sh)  # noqa: E731
        return ChunkInputs(
            spec(jnp.int32), {k: spec(v.dtype) for k, v in hparams.items()}, spec(bool), c
        )

    def fit_chunk_size(self, segment_updates: int | None, memory_fraction: float = 0.5) -> int:
        """With ``chunk_size=None``, shrink the chunk until the program that will run (a
        segment of ``segment_updates``, or the fused run when ``None``) fits
        ``memory_fraction`` of the free device memory, from XLA's memory analysis. Compiles
        that program (kept for the run); returns the chunk size."""
        n_dev = self.sharding.mesh.devices.size
        for _ in range(8):
            inputs = self._abstract_inputs()
            if segment_updates is None:
                name, fn, args = "fused", self._fused, (inputs.seeds, inputs.hparams, inputs.valid)
            else:
                name = f"segment{segment_updates}"
                fn = functools.partial(self._scan, length=segment_updates)
                carry = self.abstract_carry(inputs)
                args = (carry, inputs.hparams, inputs.valid, jax.ShapeDtypeStruct((), jnp.int32))
            compiled = self._compile(name, fn, *args)
            if not self._auto_chunk or self.plan.chunk_size <= n_dev:
                break
            try:
                stats = compiled.memory_analysis()
                need = stats.temp_size_in_bytes + stats.output_size_in_bytes
                need += stats.argument_size_in_bytes
            except Exception:  # no memory analysis on this backend: keep the chunk
                break
            local = [d for d in self.sharding.mesh.devices.ravel()
                     if d.process_index == jax.process_index()]  # fmt: skip
            free = memory_fraction * _device_memory(local[0])
            if need <= free or need <= 0:
                break
            per_run = need * n_dev / self.plan.chunk_size
            fit = _round_up(max(1, int(free * n_dev // per_run)), n_dev)
            fit = min(fit, self.plan.chunk_size // 2)
            self.plan = dataclasses.replace(self.plan, chunk_size=max(n_dev, fit))
            self._compiled.clear()
        self._auto_chunk = False
        return self.plan.chunk_size

    # -- public API ------------------------------------------------------------------------
    def inputs(self, chunk: int) -> ChunkInputs:
        return chunk_inputs(self.plan, chunk, self.sharding)

    def init(self, inputs: ChunkInputs) -> Any:
        """The chunk's initial carry (leaves ``[chunk_size, ...]``)."""
        return self._call("init", self._init, inputs.seeds, inputs.hparams)

    def run(self, carry: Any, inputs: ChunkInputs, start: int, length: int) -> tuple[Any, dict]:
        """Updates ``start .. start + length - 1``: ``(carry, metrics [chunk_size, length])``."""
        if length < 1 or start < 0 or start + length > self.num_updates:
            raise ValueError(f"Updates {start}..{start + length} are outside 0..{self.num_updates}")
        fn = functools.partial(self._scan, length=length)
        return self._call(
            f"segment{length}", fn, carry, inputs.hparams, inputs.valid, jnp.int32(start)
        )

    def run_fused(self, inputs: ChunkInputs) -> tuple[Any, dict]:
        """The whole chunk in one call: ``init`` and all ``num_updates`` updates."""
        return self._call("fused", self._fused, inputs.seeds, inputs.hparams, inputs.valid)

    def finalize(self, carry: Any, metrics: dict, inputs: ChunkInputs) -> Any:
        """Each run's ``trainer.finalize(carry, metrics)``; metrics ``[chunk_size, num_updates]``."""
        return self._call("finalize", self._finalize, carry, metrics, inputs.hparams)

    def abstract_carry(self, inputs: ChunkInputs) -> Any:
        """Shapes, dtypes and shardings of the chunk's carry (e.g. a restore target)."""
        shapes = jax.eval_shape(self._init, inputs.seeds, inputs.hparams)
        return jax.tree.map(
            lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=self.sharding), shapes
        )


__all__ = [
    "ChunkInputs",
    "ProgressFn",
    "SegmentedSweep",
    "SweepPlan",
    "SweepResult",
    "config_fn",
    "plan_sweep",
    "run_chunk",
    "batch_sharding",
    "chunk_inputs",
    "put_global",
    "run_sweep",
    "to_host",
    "validate_grid",
]
