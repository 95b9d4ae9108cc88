"""``SegmentedSweep``: a sweep's chunks as carries, trained ``K`` updates per jitted call."""

from __future__ import annotations

import collections
import functools
import hashlib
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp

from jaxrl.workflow.sweep.run import (
    ChunkInputs,
    _memory_need,
    batch_sharding,
    chunk_inputs,
    config_fn,
    fit_plan,
    nonfinite,
    plan_sweep,
)

log = logging.getLogger(__name__)

NONFINITE = "nonfinite"  # the per-update divergence metric added to every run's metrics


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
    """A sweep's batch as one carry per chunk, trained ``K`` updates per jitted call.

    Same flattening, keys, groups, chunks, padding and sharding as :func:`run_sweep`: the
    chunk's carry (every leaf ``[chunk_size, ...]``, sharded over the batch axis) comes from
    ``init``, ``run`` advances it by any number of updates (metrics ``[chunk_size, K]``), and
    ``finalize`` gives what ``jit(vmap(trainer))`` would have returned. Any segmentation gives
    the fused result (the :class:`~jaxrl.training.Trainer` contract), so the carry can be
    checkpointed between calls and resumed.

    Each group's Trainer is built once, on the group's first grid point (:meth:`trainer`);
    every numeric field of the config is an argument of the programs (``inputs.hparams``), so
    a sweep of other numeric values, in this process or a later one (JAX's persistent cache),
    runs the same compiled programs.

    Every chunk belongs to one structural group (:attr:`groups`, :meth:`group_of_chunk`);
    ``init``/``run``/``run_fused``/``finalize``/``abstract_carry`` compile one program per
    (group, kind) and dispatch on ``inputs.group``. Groups may differ in their number of
    updates (:meth:`chunk_num_updates`; :attr:`num_updates` is the largest).

    Besides the learner's metrics, every update reports ``"nonfinite"`` ``[chunk_size]`` bool:
    a non-finite ``*loss*`` metric or parameter after that update (see
    :func:`~jaxrl.workflow.sweep.nonfinite`); ``finalize`` drops it before calling the learner's.

    The updates are a ``lax.scan`` *outside* the ``vmap`` over runs, so ``progress`` (called
    through ``jax.debug.callback`` under ``lax.cond`` every ``progress_interval`` updates and
    after the group's last) fires once per update for the whole batch, with batch means.
    Programs with host callbacks are never written to JAX's persistent compilation cache; with
    ``progress_interval=0`` (report from the host between calls) they are.

        seg = SegmentedSweep(make_trainer, config, grid, num_seeds=8)
        inputs = seg.inputs(chunk=0)
        u = seg.chunk_num_updates(0)
        carry = seg.init(inputs)
        carry, m1 = seg.run(carry, inputs, start=0, length=10)
        carry, m2 = seg.run(carry, inputs, start=10, length=u - 10)
    """

    def __init__(
        self,
        make_trainer: Callable[[Any], Any],
        base_config: Any,
        grid: Mapping[str, Sequence[Any]] | None = None,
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
        self._fn = config_fn(make_trainer, base_config)
        # chunk_size=None: start with the largest group in one chunk; fit_chunk_size() shrinks
        # it from the memory analysis of the real programs (no extra compilation when it fits).
        self._auto_chunk = chunk_size is None
        self._devices = devices
        self.plan = plan_sweep(self._fn, grid, num_seeds, base_seed, chunk_size or 1 << 62, devices)
        self.sharding = batch_sharding(devices)
        self.progress = progress
        self.progress_interval = progress_interval if progress is not None else 0
        # One Trainer per structural group, built on the group's first point (concrete values).
        self._points = [self.plan.group_point(g) for g in range(len(self.plan.groups))]
        self.group_num_updates: list[int] = [
            self.trainer(g).num_updates for g in range(len(self._points))
        ]
        self.num_updates: int = max(self.group_num_updates)
        self.lower_seconds: dict[str, float] = {}  # tracing + lowering, per program
        self.compile_seconds: dict[str, float] = {}  # XLA compilation (or cache load)
        self._compiled: dict[tuple[int, str], Any] = {}

    def trainer(self, group: int) -> Any:
        """The Trainer of ``group``, built once on its first grid point (concrete values)."""
        return self._fn.trainer(self._points[group])

    @property
    def groups(self) -> list[dict[str, Any]]:
        """Structural values of each group (``[{}]`` when no grid field is structural)."""
        return self.plan.groups

    def group_of_chunk(self, chunk: int) -> int:
        return self.plan.group_of_chunk(chunk)

    def chunk_num_updates(self, chunk: int) -> int:
        """Updates of every run in ``chunk`` (its group's ``num_updates``)."""
        return self.group_num_updates[self.plan.group_of_chunk(chunk)]

    # -- the per-run pieces, vmapped over the batch ------------------------------------
    def _trainer(self, hparams: dict[str, jax.Array], group: int) -> Any:
        return self._fn.bound_trainer(self._points[group], hparams)

    def _init(self, seeds: jax.Array, hparams: dict[str, jax.Array], group: int) -> Any:
        def one(seed, h):
            key = jax.random.fold_in(jax.random.key(self.plan.base_seed), seed)
            return self._trainer(h, group).init(key)

        return jax.vmap(one)(seeds, hparams)

    def _update(self, carry, hparams, group: int):
        def one(c, h):
            trainer = self._trainer(h, group)
            c, m = trainer.update(c)
            return c, {**m, NONFINITE: nonfinite(trainer, c, m)}

        return jax.vmap(one)(carry, hparams)

    def _scan(self, carry, hparams, valid, start, length: int, group: int):
        interval, total = self.progress_interval, self.group_num_updates[group]

        def body(c, i):
            c, m = self._update(c, hparams, group)
            if interval:
                done = i + 1
                fire = (done % interval == 0) | (done == total)

                def report():
                    jax.debug.callback(self.progress, done, *_batch_summary(m, valid))

                jax.lax.cond(fire, report, lambda: None)
            return c, m

        carry, metrics = jax.lax.scan(body, carry, start + jnp.arange(length, dtype=jnp.int32))
        return carry, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), metrics)

    def _fused(self, seeds, hparams, valid, group: int):
        carry = self._init(seeds, hparams, group)
        return self._scan(carry, hparams, valid, jnp.int32(0), self.group_num_updates[group], group)

    def _finalize(self, carry, metrics, hparams, group: int):
        metrics = {k: v for k, v in metrics.items() if k != NONFINITE}
        return jax.vmap(lambda c, m, h: self._trainer(h, group).finalize(c, m))(
            carry, metrics, hparams
        )

    def _label(self, name: str, group: int) -> str:
        return name if len(self.plan.groups) == 1 else f"{name}[group{group}]"

    def _compile(self, group: int, name: str, fn: Callable, *args) -> Any:
        """Lower and compile ``fn`` for ``args`` (arrays or shapes) once per (group, name)."""
        if (group, name) not in self._compiled:
            jitted = jax.jit(functools.partial(fn, group=group), out_shardings=self.sharding)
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
            self._compiled[group, name] = compiled
            label = self._label(name, group)
            self.lower_seconds[label] = self.lower_seconds.get(label, 0.0) + t1 - t0
            self.compile_seconds[label] = (
                self.compile_seconds.get(label, 0.0) + time.perf_counter() - t1
            )
        return self._compiled[group, name]

    def _call(self, group: int, name: str, fn: Callable, *args):
        return self._compile(group, name, fn, *args)(*args)

    def _abstract_inputs(self, group: int) -> ChunkInputs:
        c, sh = self.plan.chunk_size, self.sharding
        spec = lambda dtype: jax.ShapeDtypeStruct((c,), dtype, sharding=sh)  # noqa: E731
        hparams = {k: spec(jnp.float32) for k in self.plan.arguments}
        return ChunkInputs(spec(jnp.int32), hparams, spec(bool), c, group)

    def _program_for_fit(self, group: int, segment_updates: int | None) -> Any:
        inputs = self._abstract_inputs(group)
        if segment_updates is None:
            args = (inputs.seeds, inputs.hparams, inputs.valid)
            return self._compile(group, "fused", self._fused, *args)
        length = min(segment_updates, self.group_num_updates[group])
        fn = functools.partial(self._scan, length=length)
        self._compile(group, "init", self._init, inputs.seeds, inputs.hparams)  # (run needs it)
        carry = self.abstract_carry(inputs)  # (from the init program: no second trace)
        args = (carry, inputs.hparams, inputs.valid, jax.ShapeDtypeStruct((), jnp.int32))
        return self._compile(group, f"segment{length}", fn, *args)

    def fit_chunk_size(self, segment_updates: int | None, memory_fraction: float = 0.5) -> int:
        """With ``chunk_size=None``, shrink the chunk until the programs that will run (a
        segment of ``segment_updates`` updates -- at most a group's own number -- or the fused
        run when ``None``) fit ``memory_fraction`` of the free device memory, from XLA's memory
        analysis. One chunk size serves every group: the group that needs the most memory sets
        it. Compiles each group's program (kept for the run); returns the chunk size."""

        def compile_groups(plan):
            if plan.chunk_size != self.plan.chunk_size:  # a smaller chunk: new programs
                self.plan = plan
                self._compiled.clear()
            return [self._program_for_fit(g, segment_updates) for g in range(len(plan.groups))]

        if self._auto_chunk:
            self.plan, _ = fit_plan(self.plan, compile_groups, self._devices, memory_fraction)
        else:
            compile_groups(self.plan)
        self._auto_chunk = False
        return self.plan.chunk_size

    # -- public API ------------------------------------------------------------------------
    def memory_need(self) -> int | None:
        """Device bytes of the hungriest program compiled so far, from XLA's memory analysis
        (None: nothing compiled yet, or no memory analysis on this backend)."""
        needs = [n for n in map(_memory_need, self._compiled.values()) if n is not None]
        return max(needs) if needs else None

    def inputs(self, chunk: int) -> ChunkInputs:
        """Inputs of ``chunk`` (with its ``group`` and flat run indices ``runs``)."""
        return chunk_inputs(self.plan, chunk, self.sharding)

    def init(self, inputs: ChunkInputs) -> Any:
        """The chunk's initial carry (leaves ``[chunk_size, ...]``)."""
        return self._call(inputs.group, "init", self._init, inputs.seeds, inputs.hparams)

    def run(self, carry: Any, inputs: ChunkInputs, start: int, length: int) -> tuple[Any, dict]:
        """Updates ``start .. start + length - 1``: ``(carry, metrics [chunk_size, length])``."""
        total = self.group_num_updates[inputs.group]
        if length < 1 or start < 0 or start + length > total:
            raise ValueError(f"Updates {start}..{start + length} are outside 0..{total}")
        fn = functools.partial(self._scan, length=length)
        args = (carry, inputs.hparams, inputs.valid, jnp.int32(start))
        return self._call(inputs.group, f"segment{length}", fn, *args)

    def run_fused(self, inputs: ChunkInputs) -> tuple[Any, dict]:
        """The whole chunk in one call: ``init`` and all of its group's updates."""
        args = (inputs.seeds, inputs.hparams, inputs.valid)
        return self._call(inputs.group, "fused", self._fused, *args)

    def finalize(self, carry: Any, metrics: dict, inputs: ChunkInputs) -> Any:
        """Each run's ``trainer.finalize(carry, metrics)``; metrics ``[chunk_size, updates]``."""
        args = (carry, metrics, inputs.hparams)
        return self._call(inputs.group, "finalize", self._finalize, *args)

    def abstract_carry(self, inputs: ChunkInputs) -> Any:
        """Shapes, dtypes and shardings of the chunk's carry (e.g. a restore target): the
        outputs of the compiled init program when there is one, else ``jax.eval_shape``."""
        compiled = self._compiled.get((inputs.group, "init"))
        if compiled is not None:
            shapes = compiled.out_info
        else:
            init = functools.partial(self._init, group=inputs.group)
            shapes = jax.eval_shape(init, inputs.seeds, inputs.hparams)
        return jax.tree.map(
            lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=self.sharding), shapes
        )


__all__ = ["NONFINITE", "ProgressFn", "SegmentedSweep"]
