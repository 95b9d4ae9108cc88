"""The training driver behind ``jaxrl train``: segments, checkpoints, resume, outputs.

Each chunk of the seeds x grid batch (:class:`~jaxrl.workflow.sweep.SegmentedSweep`; a chunk never
mixes two structural groups) is trained ``segment_updates`` updates per jitted call. Calls
are pipelined: the next segment is dispatched before the host fetches the previous one's
metrics (one ``jax.device_get``), appends them to ``metrics.csv``, reports progress and
checkpoints its carry (the save runs on a worker thread; a due checkpoint is skipped while the
previous one is still being written), so the host work overlaps device work. A finished chunk leaves its metrics (``chunks/chunk_NNNN.npz``)
and final carry (``final/chunk_NNNN``); a resumed run skips finished chunks, restores the
chunk in progress from its latest readable checkpoint, cuts ``metrics.csv`` back to what that
checkpoint had committed, then runs the same compiled programs on the same inputs: on the
same device and software it ends with the same bits as an uninterrupted run.

Before anything compiles the driver checks the run directory (marker, lock, writability),
prints the resolved config and the size of the run, and refuses a run whose disk estimate
exceeds the free space (unless ``--force``).

The :class:`Driver` holds the run's state; its steps live by topic: :mod:`jaxrl.cli.prepare`
(before the first segment), :mod:`jaxrl.cli.pipeline` (the segment loop and its host work),
:mod:`jaxrl.cli.resume` (checkpoints to restore), :mod:`jaxrl.cli.outputs` (the finished run).
"""

from __future__ import annotations

import sys
import time
from typing import Any

from jaxrl.cli import pipeline, prepare
from jaxrl.cli.args import TrainRequest
from jaxrl.cli.build import (  # noqa: F401  (re-exported: jaxrl.cli.train.setup_jax, ...)
    auto_segment_updates,
    base_config,
    build_sweep,
    compile_cache_dir,
    config_labels,
    make_env,
    make_trainer_fn,
    policy_maker,
    setup_jax,
)
from jaxrl.cli.pipeline import Stopped, fetch
from jaxrl.cli.prepare import Forward

try:  # the clock starts when the process does (imports included), where psutil can tell
    import psutil

    PROCESS_START = psutil.Process().create_time()
except Exception:  # pragma: no cover
    PROCESS_START = time.time()


class Driver:
    """Runs a :class:`TrainRequest` (see the module docstring)."""

    def __init__(self, req: TrainRequest, stream=None, verbose: bool = True, sweep=None):
        """``sweep``: a :class:`SegmentedSweep` of an earlier driver of the same request, to
        reuse its compiled programs (benchmarks)."""
        import jax

        from jaxrl.cli.lock import RunLock
        from jaxrl.workflow.runs import MetricsLog, RunDir

        self.req, self.spec, self.opts = req, req.spec, req.options
        self.stream = stream or sys.stderr
        self.verbose = verbose
        self.rd = RunDir(req.run_dir)
        self.lock = RunLock(self.rd.lock)
        self.log = MetricsLog(self.rd.metrics_csv)
        self.main = jax.process_index() == 0
        self.single_process = jax.process_count() == 1
        self.seg = sweep
        self.forward = (
            sweep.progress if sweep is not None and isinstance(sweep.progress, Forward) else None
        )
        self.timing = {"checkpoint_s": 0.0, "train_s": 0.0}  # this launch
        self.chunk_train_s: dict[int, float] = {}  # per chunk, over every launch
        self.committed = 0  # bytes of metrics.csv that belong to the finished run's table
        self.train_start: float | None = None
        self.units_done = 0  # segments (fused: chunks) run by this launch, for --stop-after
        self.checkpoints_written = 0
        self.ckpt = None
        self.progress = self.tb = None
        self.watchdog = None  # several processes: ends this one when a peer is lost

    def _pet(self, what: str) -> None:
        if self.watchdog is not None:
            self.watchdog.pet(what)

    def say(self, text: str) -> None:
        if self.main and self.verbose:
            print(text, flush=True)

    # -- setup (jaxrl.cli.prepare) ---------------------------------------------------------
    _check_dir = prepare.check_dir
    _acquire_lock = prepare.acquire_lock
    _already_complete = prepare.report_complete
    _print_config = prepare.print_config
    _preflight = prepare.preflight
    _build = prepare.build
    _resolve = prepare.resolve
    _write_dir = prepare.write_dir

    def _sync(self, name: str) -> None:
        """Barrier across processes (multi-host: the run directory is shared)."""
        if not self.single_process:
            from jaxrl.cli.multihost import barrier

            barrier(f"jaxrl:{name}")

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        t_begin = time.perf_counter()
        if self.req.resume:  # (read only: a finished run is left exactly as it is)
            done = self._already_complete()
            if done is not None:
                return done
        self._check_dir()
        self._acquire_lock()
        if not self.single_process:
            from jaxrl.cli.multihost import Watchdog

            self.watchdog = Watchdog(self.opts.multihost_timeout, self.stream).start()
        try:
            return self._run_locked(t_begin)
        finally:
            self.lock.release()
            if self.watchdog is not None:
                self.watchdog.stop()

    def _run_locked(self, t_begin: float) -> dict[str, Any]:
        from jaxrl.workflow.progress import Progress, TensorBoardLogger

        self._print_config()
        self._preflight()
        self._build()
        if self.req.resume:  # check the checkpoints before compiling anything
            self._check_fingerprint()
        self._resolve()
        self._write_dir()
        self._sync("run directory ready")
        seg, plan = self.seg, self.seg.plan
        chunks = range(plan.num_chunks)
        self.progress = (
            Progress(
                [seg.chunk_num_updates(c) for c in chunks],
                [len(plan.chunk_runs(c)) for c in chunks],
                stream=self.stream,
            )
            if self.opts.progress and self.main
            else None
        )
        self.forward.target = self.progress
        self.tb = (
            TensorBoardLogger(str(self.rd.tensorboard), config_labels(plan.grid))
            if self.opts.tensorboard and self.main
            else None
        )
        finished = self.rd.finished_chunks()
        results = {}
        try:
            for c in chunks:
                if c in finished:
                    results[c] = self._load_chunk(c)
                    if self.progress:
                        self.progress.start_chunk(c)
                        self.progress.finish_chunk()
                    continue
                self._pet(f"chunk {c}")
                results[c] = self._run_chunk(c)
                self._pet(f"the end of chunk {c}")
                self.units_done += int(self.spec.fused)
                if self.stopping() and c < plan.num_chunks - 1:
                    raise Stopped
        except Stopped:
            self.say(
                f"Stopped after {self.opts.stop_after} "
                f"{'chunk' if self.spec.fused else 'segment'}(s) (--stop-after); continue "
                f"with: jaxrl train --resume {self.rd.path}"
            )
            return {"complete": False, "run_dir": str(self.rd.path)}
        finally:
            if self.progress:
                self.progress.close()
            if self.tb:
                self.tb.close()
            if self.ckpt:
                self.ckpt.close()
        self.timing["wall_s"] = time.perf_counter() - t_begin
        from jaxrl.cli.outputs import finish

        return finish(self, results)

    def _check_fingerprint(self) -> None:
        from jaxrl.cli.resume import check_fingerprint

        check_fingerprint(self)

    def _checkpointer(self):
        from jaxrl.cli.resume import checkpointer

        return checkpointer(self)

    def _restore(self, c: int, inputs):
        from jaxrl.cli.resume import restore_chunk

        return restore_chunk(self, c, inputs)

    def stopping(self) -> bool:
        return self.opts.stop_after is not None and self.units_done >= self.opts.stop_after

    def _mark_train_start(self):
        if self.train_start is None:
            self.train_start = time.time()

    def _compile_total(self) -> float:
        return sum(self.seg.lower_seconds.values()) + sum(self.seg.compile_seconds.values())

    # -- chunks and segments (jaxrl.cli.pipeline) ------------------------------------------
    _load_chunk = pipeline.load_chunk
    _step = pipeline.step
    _run_chunk = pipeline.run_chunk
    _chunk_elapsed = pipeline.chunk_elapsed
    _append = pipeline.append
    _segments = pipeline.segments
    _after_segment = pipeline.after_segment


def train(req: TrainRequest, stream=None) -> dict[str, Any]:
    return Driver(req, stream).run()


__all__ = [
    "PROCESS_START",
    "Driver",
    "auto_segment_updates",
    "fetch",
    "base_config",
    "build_sweep",
    "compile_cache_dir",
    "make_trainer_fn",
    "setup_jax",
    "train",
]
