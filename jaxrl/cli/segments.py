"""The segment loop of ``jaxrl train``: each chunk's jitted segments and the files they write.

Each chunk of the seeds x grid batch (:class:`~jaxrl.workflow.sweep.SegmentedSweep`; a chunk
never mixes two structural groups) is trained ``segment_updates`` updates per jitted call. The
next segment is dispatched before the host fetches the previous one's metrics (one
``jax.device_get``), appends them to ``metrics.csv``, reports progress and checkpoints its
carry (the save runs on a worker thread; a due checkpoint is skipped while the previous one is
still being written), so the host work overlaps device work. A finished chunk leaves its
metrics (``chunks/chunk_NNNN.npz``) and final carry (``final/chunk_NNNN``); a resumed run skips
finished chunks, restores the chunk in progress from its latest readable checkpoint
(:mod:`jaxrl.cli.resume`) and cuts ``metrics.csv`` back to what that checkpoint had committed.
"""

from __future__ import annotations

import importlib
import math
import sys
import threading
import time
import warnings
from typing import Any

import jax
import numpy as np

from jaxrl.cli import resume
from jaxrl.cli.run_state import RunState
from jaxrl.workflow.atomic_io import load_npz, save_npz
from jaxrl.workflow.build import config_labels
from jaxrl.workflow.checkpoint import Checkpointer, save_tree
from jaxrl.workflow.metrics_csv import MetricsLog, csv_rows, to_csv
from jaxrl.workflow.progress import Progress, TensorBoardLogger
from jaxrl.workflow.summary import cumulative_diverged, tidy_metrics
from jaxrl.workflow.sweep import to_host

History = dict[str, np.ndarray]  # {metric: [runs, updates]} of one chunk


NONFINITE = "nonfinite"


class Stopped(Exception):
    """--stop-after reached (the run is checkpointed)."""


def fetch(metrics: dict[str, Any]) -> dict[str, np.ndarray]:
    """A segment's metrics on the host in one ``jax.device_get`` (every copy starts before any
    is waited on); arrays spread over several processes go through ``to_host``."""

    def local(x):
        return (
            isinstance(x, jax.Array)
            and x.is_fully_addressable
            and not (jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key))
        )

    if all(map(local, metrics.values())):
        return {k: np.asarray(v) for k, v in jax.device_get(dict(metrics)).items()}
    return {k: to_host(v) for k, v in metrics.items()}


def tidy_block(
    plan: Any, runs: np.ndarray, history: dict, start: int, stop: int
) -> dict[str, np.ndarray]:
    """Tidy rows of updates ``start + 1 .. stop`` of a chunk's runs ``runs`` (of the sweep's
    ``plan``) from its history ``{name: [runs, updates]}``: the sweep's per-update
    ``nonfinite`` flag becomes the cumulative ``diverged`` column (all False when the sweep
    does not report it)."""
    metrics = {k: np.asarray(v)[:, start:stop] for k, v in history.items() if k != NONFINITE}
    if NONFINITE in history:
        metrics["diverged"] = cumulative_diverged(history[NONFINITE])[:, start:stop]
    else:
        metrics["diverged"] = np.zeros((len(runs), stop - start), bool)
    return tidy_metrics(plan.grid, plan.num_seeds, metrics, runs=runs, start=start)


def import_in_background(name: str) -> None:
    """Start importing module ``name`` on a thread (overlapping device work); whoever imports
    it next waits for that import to finish."""
    if name not in sys.modules:
        threading.Thread(target=importlib.import_module, args=(name,), daemon=True).start()


class SegmentLoop:
    """Trains the chunks of a prepared run (:mod:`jaxrl.cli.prepare`) and owns what they
    write while they go: ``metrics.csv``, chunk files, checkpoints, final carries, progress
    and TensorBoard scalars; its counters are the run's timing (:mod:`jaxrl.cli.outputs`)."""

    def __init__(self, state: RunState, ckpt: Checkpointer | None = None):
        """``ckpt``: the checkpoints of a resumed run (:func:`jaxrl.cli.resume.open_checkpointer`);
        a new run creates its folder with the first save."""
        self.state = state
        self.log = MetricsLog(state.rd.metrics_csv)
        self.ckpt = ckpt
        self.progress: Progress | None = None
        self.tb: TensorBoardLogger | None = None
        self.committed = 0  # bytes of metrics.csv that belong to the finished run's table
        self.chunk_train_s: dict[int, float] = {}  # per chunk, over every launch
        self.train_s = 0.0  # this launch's
        self.checkpoint_s = 0.0  # this launch's
        self.checkpoints_written = 0
        self.train_start: float | None = None  # time.time() of the first dispatch
        self.units_done = 0  # segments (fused: chunks) run by this launch, for --stop-after
        self._runs = np.zeros(0, int)  # the current chunk's flat run indices
        self._clock = (0.0, 0.0, 0.0)  # the current chunk's (t0, compile total at t0, prior)

    # -- the chunks --------------------------------------------------------------------
    def run(self) -> dict[int, History]:
        """Every chunk's history (finished ones read back); :class:`Stopped` at
        ``--stop-after``."""
        state = self.state
        seg, opts = state.seg, state.opts
        chunks = range(seg.plan.num_chunks)
        if opts.progress and state.main:
            sizes = [len(seg.plan.chunk_runs(c)) for c in chunks]
            updates = [seg.chunk_num_updates(c) for c in chunks]
            self.progress = Progress(updates, sizes, stream=state.stream)
        state.forward.target = self.progress
        if opts.tensorboard and state.main:
            self.tb = TensorBoardLogger(str(state.rd.tensorboard), config_labels(seg.plan.grid))
        finished = state.rd.finished_chunks()
        results = {}
        try:
            for c in chunks:
                if c in finished:
                    results[c] = self.load_chunk(c)
                    if self.progress:
                        self.progress.start_chunk(c)
                        self.progress.finish_chunk()
                    continue
                state.pet(f"chunk {c}")
                results[c] = self.run_chunk(c)
                state.pet(f"the end of chunk {c}")
                self.units_done += int(state.spec.fused)
                if self.stopping() and c < len(chunks) - 1:
                    raise Stopped
        finally:
            for closing in (self.progress, self.tb, self.ckpt):
                if closing is not None:
                    closing.close()
        return results

    def stopping(self) -> bool:
        stop_after = self.state.opts.stop_after
        return stop_after is not None and self.units_done >= stop_after

    def load_chunk(self, c: int) -> History:
        """The history of finished chunk ``c`` (from its npz file)."""
        state = self.state
        data = load_npz(state.rd.chunk_file(c))
        fp = str(data.pop("_fingerprint", ""))
        if fp != state.fingerprint:
            raise ValueError(
                f"{state.rd.chunk_file(c)} was written by a different run configuration "
                f"(fingerprint {fp or 'missing'}, this run {state.fingerprint})"
            )
        self.chunk_train_s[c] = float(data.pop("_train_s", 0.0))
        self.committed = int(data.pop("_metrics_bytes", self.committed))
        return data

    def run_chunk(self, c: int) -> History:
        """Train chunk ``c`` (fused, or segment by segment from its latest checkpoint); save
        its final carry (``--save-final``) and its history; returns the history."""
        state = self.state
        seg = state.seg
        inputs = seg.inputs(c)
        n = inputs.num_valid
        self._runs = np.asarray(inputs.runs)
        t0, c0 = time.perf_counter(), state.compile_seconds()
        prior = 0.0
        if state.spec.fused:
            if state.main:  # (process 0 owns metrics.csv)
                self.log.truncate(self.committed)
            if self.progress:
                self.progress.start_chunk(c)
                self.progress.start_clock(state.compile_seconds)
            carry, metrics = seg.run_fused(inputs)
            self._mark_train_start()
            history = {k: v[:n] for k, v in fetch(metrics).items()}
            self.committed = self._append(history, 0, seg.chunk_num_updates(c))
            if self.tb:
                self.tb.log(history, self._config_ids, 0)
        else:
            carry, history, start = None, {}, 0
            restored = resume.restore_chunk(state, self.ckpt, c, inputs)
            if restored is not None:
                carry, history, meta = restored
                start = int(meta["updates_done"])
                prior = float(meta.get("train_s", 0.0))
                self.committed = int(meta.get("metrics_bytes", self.committed))
            if state.main:  # (process 0 owns metrics.csv)
                self.log.truncate(self.committed)
            if carry is None:
                carry = seg.init(inputs)
            if self.progress:
                steps = history["env_steps"][:, -1].sum() if start and "env_steps" in history else 0
                self.progress.start_chunk(c, start, float(steps))
                self.progress.start_clock(state.compile_seconds)  # (the first segment is timed)
            self._clock = (t0, c0, prior)
            carry = self._segments(c, inputs, carry, history, start)
        elapsed = self._elapsed((t0, c0, 0.0))  # this launch's time on the chunk
        self.train_s += elapsed
        self.chunk_train_s[c] = prior + elapsed
        if self.progress:
            self.progress.finish_chunk()
        if state.opts.save_final:  # the real runs only (no padding)
            if n < seg.plan.chunk_size:
                carry = jax.jit(lambda t: jax.tree.map(lambda x: x[:n], t))(carry)
            save_tree(state.rd.final_dir(c).absolute(), carry)
        if state.main:
            extra = {
                "_fingerprint": np.asarray(state.fingerprint),
                "_train_s": np.asarray(self.chunk_train_s[c]),
                "_metrics_bytes": np.asarray(self.committed),
            }
            save_npz(state.rd.chunk_file(c), {**history, **extra})
        return history

    # -- the segments of a chunk -------------------------------------------------------
    def _segments(self, c: int, inputs: Any, carry: Any, history: History, start: int) -> Any:
        """Run chunk ``c``'s segments from update ``start``, each dispatched before the host
        work of the one before (:meth:`_after_segment`); returns the final carry."""
        seg, k = self.state.seg, self.state.spec.segment_updates
        u = seg.chunk_num_updates(c)
        pending = None
        for s in range(start, u, k):
            length = min(k, u - s)
            new_carry, metrics = seg.run(carry, inputs, s, length)  # dispatched, not waited on
            if pending is None:  # the checkpoints' library, while the device works
                import_in_background("orbax.checkpoint")
            self._mark_train_start()
            if pending is not None:
                self._after_segment(c, inputs, history, *pending)
            pending, carry = (s, length, new_carry, metrics), new_carry
        if pending is not None:
            self._after_segment(c, inputs, history, *pending)
        return carry

    def _after_segment(
        self, c: int, inputs: Any, history: History, s: int, length: int, carry: Any, metrics
    ) -> None:
        """The host work of segment ``s``: fetch its metrics into ``history``, append them to
        ``metrics.csv``, report progress, checkpoint when due; raises :class:`Stopped`."""
        state = self.state
        n, u = inputs.num_valid, state.seg.chunk_num_updates(c)
        host = {k: v[:n] for k, v in fetch(metrics).items()}  # (waits for segment s)
        for k, v in host.items():
            history[k] = np.concatenate([history[k], v], axis=1) if k in history else v
        done = s + length
        state.pet(f"chunk {c}, after update {done}")
        self.committed = self._append(history, s, done)
        if self.progress:
            steps = float(host["env_steps"][:, -1].mean()) if "env_steps" in host else 0.0
            ret = host.get("episode_return")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                last = float(np.nanmean(ret[:, -1])) if ret is not None else math.nan
            self.progress.report(done, steps, last)
        if self.tb:
            self.tb.log(host, self._config_ids, s)
        self.units_done += 1
        index = done // state.spec.segment_updates
        must = done == u or self.stopping()  # the chunk's end, or --stop-after
        # A due checkpoint is skipped while the previous one is still being written: the run
        # never waits for the disk (which segments are saved does not change the results).
        # (With several processes every one must take the same decision: they wait instead.)
        busy = state.single_process and self.ckpt is not None and self.ckpt.busy()
        if must or (index % state.opts.checkpoint_every == 0 and not busy):
            self._checkpoint(c, done, carry, history, must)
        if self.stopping() and done < u:
            raise Stopped

    def _checkpoint(self, c: int, done: int, carry: Any, history: History, wait: bool) -> None:
        state = self.state
        t = time.perf_counter()
        meta = {
            "chunk": c,
            "updates_done": done,
            "fingerprint": state.fingerprint,
            "metrics_bytes": self.committed,
            "train_s": self._elapsed(self._clock),
        }
        if self.ckpt is None:  # the folder is created with the first save
            opts = state.opts
            self.ckpt = Checkpointer(state.rd.checkpoints, opts.keep_checkpoints, asynchronous=True)
        # The step is unique across chunks: updates of the chunks before, plus ``done``.
        step = sum(state.seg.chunk_num_updates(i) for i in range(c)) + done
        self.ckpt.save(step, carry, history, meta)
        if wait:
            self.ckpt.wait()
        self.checkpoint_s += time.perf_counter() - t
        self.checkpoints_written += 1

    # -- bookkeeping -------------------------------------------------------------------
    @property
    def _config_ids(self) -> np.ndarray:
        return self._runs // self.state.spec.num_seeds

    def _mark_train_start(self) -> None:
        if self.train_start is None:
            self.train_start = time.time()

    def _elapsed(self, clock: tuple[float, float, float]) -> float:
        """Training seconds on a chunk since ``clock = (t0, compile total at t0, prior)``, less
        the compile time spent meanwhile, plus ``prior`` (earlier launches)."""
        t0, c0, prior = clock
        return prior + time.perf_counter() - t0 - (self.state.compile_seconds() - c0)

    def _append(self, history: History, start: int, stop: int) -> int:
        """Append updates ``start + 1 .. stop`` of the current chunk to ``metrics.csv``
        (process 0); returns the committed size (computed the same on every process)."""
        columns = tidy_block(self.state.seg.plan, self._runs, history, start, stop)
        text = (to_csv(columns) if self.committed == 0 else csv_rows(columns)).encode()
        committed = self.committed + len(text)
        if self.state.main and self.log.append(columns, text) != committed:  # (formatted once)
            raise RuntimeError(f"{self.log.path} does not hold the {committed} bytes expected")
        return committed


__all__ = ["History", "SegmentLoop", "Stopped", "fetch", "import_in_background", "tidy_block"]
