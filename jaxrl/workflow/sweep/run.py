"""``run_sweep``: the whole grid x seeds batch, one ``jit(vmap)`` program per structural group.

Also the pieces shared with :class:`~jaxrl.workflow.sweep.SegmentedSweep`: the sharding of the batch
axis, chunk inputs, memory-based chunk sizes, and the per-update divergence flag.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxrl.config import is_numeric_field, numeric_values, with_numeric
from jaxrl.workflow.sweep.grid import SweepPlan, normalize_grid, structural_fields, validate_grid
from jaxrl.workflow.sweep.result import ChunkOutput, SweepResult, assemble, to_host

log = logging.getLogger(__name__)

SweepFn = Callable[[jax.Array, dict[str, Any]], Any]

BATCH_AXIS = "batch"

# What memory analysis raises where a backend lacks it (or returns None: AttributeError).
_NO_MEMORY_ANALYSIS = (NotImplementedError, AttributeError, jax.errors.JaxRuntimeError)


def nonfinite(trainer: Any, carry: Any, metrics: Any) -> jax.Array:
    """``[]`` bool: a trained parameter is non-finite (``trainer.params(carry)`` when the
    Trainer has it, else every floating-point leaf of ``carry``), or a metric named ``*loss*``
    is infinite.

    A NaN loss metric alone does not count: learners report NaN for "no gradient step in this
    update" (off-policy learners before ``learning_starts``), and a NaN from a real gradient
    step reaches the parameters in that same update."""
    get = getattr(trainer, "params", None)
    tree = get(carry) if callable(get) else carry
    losses = [v for k, v in metrics.items() if "loss" in k] if isinstance(metrics, Mapping) else []
    bad = jnp.zeros((), bool)
    for x in filter(_is_float, jax.tree.leaves(tree)):
        bad = bad | ~jnp.all(jnp.isfinite(x))
    for x in filter(_is_float, losses):
        bad = bad | jnp.any(jnp.isinf(x))
    return bad


def _is_float(x: Any) -> bool:
    return hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.inexact)


def _is_trainer(t: Any) -> bool:
    return all(hasattr(t, a) for a in ("init", "update", "num_updates", "finalize"))


def train_flagged(trainer: Any, key: jax.Array) -> tuple[Any, jax.Array]:
    """``(trainer(key), diverged)``: the run, and whether :func:`nonfinite` held after any
    update (the same ``init``/``update``/``finalize`` scan as ``Trainer.__call__``)."""

    def body(state, _):
        carry, bad = state
        carry, metrics = trainer.update(carry)
        return (carry, bad | nonfinite(trainer, carry, metrics)), metrics

    init = (trainer.init(key), jnp.zeros((), bool))
    (carry, bad), metrics = jax.lax.scan(body, init, None, length=trainer.num_updates)
    return trainer.finalize(carry, metrics), bad


class ConfigFn:
    """The sweep function of :func:`config_fn`: ``fn(key, hparams) -> result`` (and
    ``fn.flagged(key, hparams) -> (result, diverged)``), plus :meth:`trainer`, the Trainer of
    one concrete point, and :meth:`batched_run`, the per-run function a sweep vmaps."""

    def __init__(self, make_trainer: Callable[[Any], Any], base_config: Any):
        self.make_trainer = make_trainer
        self.base_config = base_config
        self._trainers: dict[tuple, Any] = {}

    def trainer(self, point: Mapping[str, Any] | None = None) -> Any:
        """``make_trainer`` of the base config at ``point`` (concrete values, validated; built
        once per point)."""
        point = dict(point or {})
        key = tuple(sorted(point.items()))
        if key not in self._trainers:
            self._trainers[key] = self.make_trainer(dataclasses.replace(self.base_config, **point))
        return self._trainers[key]

    def bound_trainer(self, point: Mapping[str, Any], hparams: Mapping[str, Any]) -> Any:
        """The Trainer of ``point``'s structural group with the numeric ``hparams`` (traced):
        :meth:`trainer` of ``point`` (built once, on concrete values) with its program rebound
        (:meth:`~jaxrl.training.Trainer.with_hparams`). A Trainer of plain closures (no
        program) is built again, inside the trace, from the config with ``hparams``."""
        trainer = self.trainer(point)
        if getattr(trainer, "program", None) is not None:
            return trainer.with_hparams(with_numeric(trainer.hparams, hparams))
        base = self.base_config
        static = {k: v for k, v in point.items() if not is_numeric_field(base, k, (v,))}
        return self.make_trainer(with_numeric(dataclasses.replace(base, **static), hparams))

    def batched_run(self, point: Mapping[str, Any] | None = None) -> Callable:
        """``run(key, hparams) -> (result, diverged or None)`` of the runs of ``point``'s
        structural group (:meth:`bound_trainer`; :func:`train_flagged`)."""
        point = dict(point or {})
        self.trainer(point)  # built (and validated) before anything is traced

        def run(key: jax.Array, hparams: dict[str, Any]) -> tuple[Any, jax.Array | None]:
            trainer = self.bound_trainer(point, hparams)
            return train_flagged(trainer, key) if _is_trainer(trainer) else (trainer(key), None)

        return run

    def __call__(self, key: jax.Array, hparams: dict[str, Any]) -> Any:
        return self.flagged(key, hparams)[0]

    def flagged(self, key: jax.Array, hparams: dict[str, Any]) -> tuple[Any, jax.Array | None]:
        """``(result, diverged)`` of one run; ``hparams`` may mix structural (Python) values
        and numeric (traced) ones."""
        static = {k: v for k, v in hparams.items() if not _is_traced(v)}
        numeric = {k: v for k, v in hparams.items() if _is_traced(v)}
        return self.batched_run(static)(key, numeric)


def _is_traced(value: Any) -> bool:
    return isinstance(value, jax.core.Tracer)


def config_fn(make_trainer: Callable[[Any], Callable], base_config: Any) -> ConfigFn:
    """Turn ``config -> Trainer`` into a sweep function over the config's grid fields.

    :func:`run_sweep` validates every grid point concretely first (:func:`validate_grid`),
    builds one Trainer per structural group from the group's first point, and passes every
    numeric field of the config (the grid's values and the base config's others) to its
    program as arrays: the compiled program serves any numeric values (see
    :class:`ConfigFn`). A ``make_trainer`` returning a plain ``train(key)`` function is run as
    it is (no divergence flag).
    """
    return ConfigFn(make_trainer, base_config)


def _mesh(devices: Sequence[jax.Device] | None) -> Mesh:
    devices = list(jax.devices() if devices is None else devices)
    return Mesh(np.asarray(devices), (BATCH_AXIS,))


def _round_up(n: int, multiple: int) -> int:
    return -(-n // multiple) * multiple


def _memory_need(compiled: Any) -> int | None:
    """Device bytes of a compiled program from XLA's memory analysis (None: unavailable)."""
    try:
        stats = compiled.memory_analysis()
        return stats.temp_size_in_bytes + stats.output_size_in_bytes + stats.argument_size_in_bytes
    except _NO_MEMORY_ANALYSIS as exc:
        log.debug("No memory analysis on this backend (%s: %s)", type(exc).__name__, exc)
        return None


def fit_plan(
    plan: SweepPlan,
    compile_groups: Callable[[SweepPlan], list[Any]],
    devices: Sequence[jax.Device] | None = None,
    memory_fraction: float = 0.5,
) -> tuple[SweepPlan, list[Any]]:
    """Shrink ``plan.chunk_size`` until every group's compiled program fits
    ``memory_fraction`` of the free device memory, from XLA's memory analysis of the programs
    that will run (``compile_groups(plan)``: one compiled program per group, at
    ``plan.chunk_size``). Returns the plan and the last programs compiled, which serve the
    run: a chunk that fits at first costs no compilation beyond the run's own."""
    mesh_devices = _mesh(devices).devices.ravel()
    n_dev = len(mesh_devices)
    local = [d for d in mesh_devices if d.process_index == jax.process_index()]
    for _ in range(8):
        compiled = compile_groups(plan)
        if plan.chunk_size <= n_dev:
            break
        needs = [_memory_need(c) for c in compiled]
        if any(n is None for n in needs):  # no memory analysis here: keep the chunk
            log.warning(
                "No memory analysis on this backend; keeping chunk_size %d", plan.chunk_size
            )
            break
        need, free = max(needs), memory_fraction * _device_memory(local[0])
        if need <= free or need <= 0:
            break
        per_run = need * n_dev / plan.chunk_size  # (need: bytes per device)
        fit = min(_round_up(max(1, int(free * n_dev // per_run)), n_dev), plan.chunk_size // 2)
        log.debug(
            "Chunk of %d runs needs %d bytes (free %d): trying %d", plan.chunk_size, need, free, fit
        )
        plan = dataclasses.replace(plan, chunk_size=max(n_dev, fit))
    return plan, compiled


def _device_memory(device: jax.Device) -> int:
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except ImportError:
        return 4 << 30


def make_batched(
    fn: SweepFn,
    base_seed: int,
    static: Mapping[str, Any] | None = None,
    point: Mapping[str, Any] | None = None,
):
    """``jit(vmap(seed_index, hparams -> fn(key, {**hparams, **static})))``; with a
    :func:`config_fn` it returns ``(outputs, diverged [B])``, else ``outputs``. A
    :func:`config_fn`'s Trainer is built on ``point`` (the group's first grid point; default:
    ``static``) before anything is traced."""
    static = dict(static or {})
    if isinstance(fn, ConfigFn):
        run = fn.batched_run({**static, **(point or {})})

        def one_flagged(seed_index, hparams):
            return run(jax.random.fold_in(jax.random.key(base_seed), seed_index), hparams)

        return jax.jit(jax.vmap(one_flagged))

    def one(seed_index, hparams):
        key = jax.random.fold_in(jax.random.key(base_seed), seed_index)
        return fn(key, {**hparams, **static})

    return jax.jit(jax.vmap(one))


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """Sharding of a batch's leading axis over ``devices`` (default: all, every process)."""
    return NamedSharding(_mesh(devices), PartitionSpec(BATCH_AXIS))


def put_global(x: np.ndarray, sharding: NamedSharding) -> jax.Array:
    """A host array (the same on every process) as a global array sharded on its leading axis."""
    x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])


class ChunkInputs(NamedTuple):
    """The inputs of one chunk, padded to ``plan.chunk_size`` by repeating its first run."""

    seeds: jax.Array  # [chunk_size] int32 seed index k of each run
    hparams: dict[str, jax.Array]  # {name: [chunk_size]} float32, every numeric field
    #   (plan.arguments: the grid's and the base config's others)
    valid: jax.Array  # [chunk_size] bool, False on padding
    num_valid: int  # real runs (the first num_valid entries)
    group: int = 0  # structural group (plan.groups[group] are its Python values)
    runs: np.ndarray | None = None  # [num_valid] flat (point-major) run index of each real run


def chunk_inputs(plan: SweepPlan, chunk: int, sharding: NamedSharding) -> ChunkInputs:
    """Seeds, numeric hyperparameters and padding mask of ``chunk``, sharded on the batch."""
    seeds, hparams = plan.flat_inputs()
    runs = plan.chunk_runs(chunk)
    n = len(runs)
    pad = np.concatenate([runs, np.full(plan.chunk_size - n, runs[0])])
    valid = np.arange(plan.chunk_size) < n
    put = lambda x: put_global(x[pad], sharding)  # noqa: E731
    return ChunkInputs(
        put(seeds),
        {k: put(v) for k, v in hparams.items()},
        put_global(valid, sharding),
        n,
        plan.group_of_chunk(chunk),
        runs,
    )


def plan_sweep(
    fn: SweepFn,
    grid: Mapping[str, Sequence[Any]] | None,
    num_seeds: int,
    base_seed: int = 0,
    chunk_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    memory_fraction: float = 0.5,
) -> SweepPlan:
    """Validate the grid, find its structural groups and choose a chunk size (a multiple of
    the device count, at most the largest group; ``None``: the largest that fits, compiling
    each group's program as :func:`run_sweep` does)."""
    if num_seeds < 1:
        raise ValueError(f"num_seeds must be >= 1, got {num_seeds}")
    if chunk_size is not None and chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    base_config = getattr(fn, "base_config", None)
    grid = normalize_grid(base_config, grid)
    if base_config is not None:
        validate_grid(base_config, grid)
    n_dev = len(_mesh(devices).devices.ravel())
    constants = {}
    if isinstance(fn, ConfigFn):
        values = numeric_values(base_config).items()
        constants = {k: float(v) for k, v in values if k not in grid}
    plan = SweepPlan(grid, num_seeds, base_seed, 1, structural_fields(base_config, grid), constants)
    largest = _round_up(plan.max_group_runs, n_dev)
    plan = dataclasses.replace(
        plan, chunk_size=_round_up(min(chunk_size or largest, largest), n_dev)
    )
    if chunk_size is None:
        programs = _programs(fn, plan)
        plan, _ = _fit_batched(programs, plan, devices, memory_fraction)
    return plan


def _fit_batched(
    programs: Sequence[Callable],
    plan: SweepPlan,
    devices: Sequence[jax.Device] | None,
    memory_fraction: float,
) -> tuple[SweepPlan, list[Any]]:
    """:func:`fit_plan` over :func:`run_sweep`'s jitted programs (one per group)."""
    sharding = batch_sharding(devices)

    def compile_groups(p: SweepPlan) -> list[Any]:
        spec = lambda dtype: jax.ShapeDtypeStruct((p.chunk_size,), dtype, sharding=sharding)  # noqa: E731
        args = (spec(jnp.int32), {k: spec(jnp.float32) for k in p.arguments})
        return [program.lower(*args).compile() for program in programs]

    return fit_plan(plan, compile_groups, devices, memory_fraction)


def _programs(fn: SweepFn, plan: SweepPlan) -> list[Callable]:
    """:func:`make_batched` of every group (a Trainer built on each group's first point)."""
    return [
        make_batched(fn, plan.base_seed, static, plan.group_point(g))
        for g, static in enumerate(plan.groups)
    ]


def _run(
    fn: SweepFn, batched: Callable, plan: SweepPlan, chunk: int, sharding: NamedSharding
) -> ChunkOutput:
    seeds, hparams, _, n, *_ = chunk_inputs(plan, chunk, sharding)
    out = batched(seeds, hparams)
    values, flags = out if isinstance(fn, ConfigFn) else (out, None)
    trim = lambda x: to_host(x)[:n]  # noqa: E731
    return ChunkOutput(jax.tree.map(trim, values), None if flags is None else trim(flags))


def _check_structures(plan: SweepPlan, programs: Sequence[Callable]) -> None:
    """Before running: every group's outputs must share one tree structure (shapes may differ:
    they are padded), or they cannot be assembled into one result."""
    b = plan.chunk_size
    args = (
        jax.ShapeDtypeStruct((b,), jnp.int32),
        {k: jax.ShapeDtypeStruct((b,), jnp.float32) for k in plan.arguments},
    )
    trees = [jax.tree.structure(jax.eval_shape(p, *args)) for p in programs]
    for g, tree in enumerate(trees):
        if tree != trees[0]:
            raise ValueError(
                f"Sweep groups {plan.groups[0]} and {plan.groups[g]} return outputs of different "
                "structure (e.g. hidden_sizes of different depth), which one SweepResult cannot "
                "hold; sweep them separately, or return only what they share (e.g. the metrics)"
            )


def run_chunk(
    fn: SweepFn,
    plan: SweepPlan,
    chunk: int,
    devices: Sequence[jax.Device] | None = None,
    _batched: Callable | None = None,
) -> Any:
    """Run one chunk (padded to ``plan.chunk_size`` so a group's chunks share one compilation);
    its outputs, leaves ``[num_valid, ...]`` (the runs ``plan.chunk_runs(chunk)``)."""
    group = plan.group_of_chunk(chunk)
    batched = _batched or make_batched(
        fn, plan.base_seed, plan.groups[group], plan.group_point(group)
    )
    return _run(fn, batched, plan, chunk, batch_sharding(devices)).values


def run_sweep(
    fn: SweepFn,
    grid: Mapping[str, Sequence[Any]] | None = None,
    num_seeds: int = 1,
    base_seed: int = 0,
    chunk_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    completed: Mapping[int, Any] | None = None,
    on_chunk: Callable[[int, ChunkOutput], None] | None = None,
) -> SweepResult:
    """Run the full ``grid x seeds`` product; see the package docstring.

    Args:
      fn: ``fn(key, hparams) -> pytree`` (e.g. from :func:`config_fn`).
      grid: ``{field: values}``; numeric fields are vmapped, structural ones (see
        :mod:`jaxrl.workflow.sweep.grid`) get one compiled program per combination (empty: seeds only).
      num_seeds: seeds per grid point; seed ``k`` uses ``fold_in(key(base_seed), k)``.
      chunk_size: runs per jitted call (rounded up to a multiple of the device count);
        ``None`` picks the largest that fits half the free device memory, from XLA's memory
        analysis of the programs that then run (no program is compiled only to measure).
      devices: devices to shard the batch over (default: all).
      completed: :class:`ChunkOutput` of chunks already done (e.g. loaded from disk): not
        rerun (a plain pytree of outputs is accepted too; then ``diverged`` is unknown).
        Needs an explicit ``chunk_size`` (the one those chunks were run with).
      on_chunk: called with ``(chunk_index, ChunkOutput)`` after each chunk (e.g. to save it).
    """
    if completed and chunk_size is None:
        raise ValueError(
            "completed chunks need the chunk_size they were run with (chunk "
            "indices depend on it); pass chunk_size"
        )
    plan = plan_sweep(fn, grid, num_seeds, base_seed, chunk_size or 1 << 62, devices)
    sharding = batch_sharding(devices)
    programs = _programs(fn, plan)
    if len(programs) > 1:
        _check_structures(plan, programs)
    if chunk_size is None:  # the chunk that fits, and its compiled programs serve the run
        plan, programs = _fit_batched(programs, plan, devices, 0.5)
    done = dict(completed or {})
    for c in range(plan.num_chunks):
        if c in done:
            continue
        done[c] = _run(fn, programs[plan.group_of_chunk(c)], plan, c, sharding)
        if on_chunk is not None:
            on_chunk(c, done[c])
    return assemble(plan, done)


__all__ = [
    "BATCH_AXIS",
    "ChunkInputs",
    "ConfigFn",
    "SweepFn",
    "batch_sharding",
    "chunk_inputs",
    "config_fn",
    "fit_plan",
    "nonfinite",
    "plan_sweep",
    "put_global",
    "run_chunk",
    "run_sweep",
    "train_flagged",
]
