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
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings
from typing import Any

import numpy as np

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

try:  # the clock starts when the process does (imports included), where psutil can tell
    import psutil

    PROCESS_START = psutil.Process().create_time()
except Exception:  # pragma: no cover
    PROCESS_START = time.time()


def fetch(metrics: dict[str, Any]) -> dict[str, np.ndarray]:
    """A segment's metrics on the host in one ``jax.device_get`` (every copy starts before any
    is waited on); arrays spread over several processes go through ``to_host``."""
    import jax

    from jaxrl.workflow.sweep import to_host

    def local(x):
        return (
            isinstance(x, jax.Array)
            and x.is_fully_addressable
            and not (jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key))
        )

    if all(map(local, metrics.values())):
        return {k: np.asarray(v) for k, v in jax.device_get(dict(metrics)).items()}
    return {k: to_host(v) for k, v in metrics.items()}


def _import_in_background(name: str) -> None:
    """Start importing module ``name`` on a thread (overlapping device work); whoever imports
    it next waits for that import to finish."""
    import importlib
    import threading

    if name not in sys.modules:
        threading.Thread(target=importlib.import_module, args=(name,), daemon=True).start()


class _Stopped(Exception):
    """--stop-after reached (the run is checkpointed)."""


class _Forward:
    """The progress callback baked into programs; forwards to the current reporter."""

    def __init__(self):
        self.target = None

    def __call__(self, *args):
        if self.target is not None:
            self.target(*args)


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
            sweep.progress if sweep is not None and isinstance(sweep.progress, _Forward) else None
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

    # -- setup -----------------------------------------------------------------------------
    def _check_dir(self) -> None:
        """Refuse what would lose data, before writing anything."""
        from jaxrl.cli.preflight import check_run_dir

        check_run_dir(self.rd, self.req.resume, self.opts.overwrite)

    def _acquire_lock(self) -> None:
        if not self.main:  # process 0 owns the run directory
            return
        try:
            self.rd.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"Cannot create the run directory {self.rd.path}: {exc}") from None
        self.lock.acquire()

    def _already_complete(self) -> dict[str, Any] | None:
        """The summary of a finished run with this spec (nothing to do), else ``None``."""
        from jaxrl.cli.outputs import already_complete

        summary = already_complete(self.rd, self.spec)
        if summary is not None:
            from jaxrl.workflow.summary import format_summary

            self.say(format_summary(summary["configs"], tuple(self.spec.grid), "episode_return"))
            self.say(f"{self.rd.path} is already complete: nothing to do")
        return summary

    def _print_config(self) -> None:
        import yaml

        self.say("# resolved config (" + str(self.rd.path / "config.yaml") + ")")
        self.say(yaml.safe_dump(self.spec.to_dict(), sort_keys=False).rstrip())

    def _preflight(self) -> None:
        from jaxrl.cli.preflight import check_disk, estimate_run, format_bytes

        est = estimate_run(
            make_trainer_fn(self.spec), self.req.config, self.spec.grid, self.opts, self.spec
        )
        need, free = check_disk(est, self.rd.path, self.opts.force)
        self.estimate = est
        self.say(f"[jaxrl] {est.describe()}; free {format_bytes(free)}")
        if need > free:
            self.say("[jaxrl] warning: the disk estimate exceeds the free space (--force)")

    def _build(self) -> None:
        if self.seg is None:
            forward = _Forward() if self.opts.progress else None
            self.seg = build_sweep(self.spec, self.req.config, forward)
            self.forward = forward
        if self.forward is None:
            self.forward = _Forward()

    def _resolve(self) -> None:
        """Fix segment length and chunk size (compiling the main programs) into the spec."""
        from jaxrl.cli.preflight import format_bytes
        from jaxrl.workflow.progress import CompileTicker

        seg, spec, opts = self.seg, self.spec, self.opts
        u = seg.num_updates
        k = None if spec.fused else min(spec.segment_updates or auto_segment_updates(u), u)
        interval = opts.progress_interval
        if interval is None:
            interval = max(1, u // 100) if spec.fused else 0
        seg.progress_interval = interval if opts.progress else 0
        stored_chunk = spec.chunk_size
        ticker = CompileTicker(self.stream, enabled=self.main and self.opts.progress)
        if self.watchdog is not None:
            self.watchdog.pause("compiling")
        with ticker:
            chunk = seg.fit_chunk_size(k)
        self._pet("the other processes after compiling")
        if self.req.resume and stored_chunk is not None and chunk != stored_chunk:
            raise ValueError(
                f"{self.rd.path} was run with chunk_size {stored_chunk}, which is not a "
                f"multiple of the {seg.sharding.mesh.devices.size} devices here"
            )
        self.spec = dataclasses.replace(spec, segment_updates=k, chunk_size=chunk)
        self.fingerprint = self.spec.fingerprint()
        memory = seg.memory_need()
        self.say(
            f"[jaxrl] {seg.plan.num_chunks} chunk(s) of up to {chunk} runs"
            + (f"; device memory per chunk {format_bytes(memory)}" if memory else "")
        )

    def _write_dir(self) -> None:
        from jaxrl.workflow.runs import environment_info, write_json

        rd = self.rd
        if self.req.resume or not self.main:
            return
        if rd.is_run_dir():
            rd.remove_contents()  # (--overwrite, checked before: only what jaxrl wrote)
        rd.write_marker()
        rd.write_spec(self.spec)
        write_json(rd.environment, environment_info())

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
                    raise _Stopped
        except _Stopped:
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

    def _load_chunk(self, c: int) -> dict[str, np.ndarray]:
        from jaxrl.workflow.runs import load_npz

        data = load_npz(self.rd.chunk_file(c))
        fp = str(data.pop("_fingerprint", ""))
        if fp != self.fingerprint:
            raise ValueError(
                f"{self.rd.chunk_file(c)} was written by a different run configuration "
                f"(fingerprint {fp or 'missing'}, this run {self.fingerprint})"
            )
        self.chunk_train_s[c] = float(data.pop("_train_s", 0.0))
        self.committed = int(data.pop("_metrics_bytes", self.committed))
        return data

    def stopping(self) -> bool:
        return self.opts.stop_after is not None and self.units_done >= self.opts.stop_after

    def _mark_train_start(self):
        if self.train_start is None:
            self.train_start = time.time()

    def _step(self, c: int, done: int) -> int:
        """Checkpoint step of ``done`` updates into chunk ``c``: unique across chunks."""
        return sum(self.seg.chunk_num_updates(i) for i in range(c)) + done

    def _restore(self, c: int, inputs):
        from jaxrl.cli.resume import restore_chunk

        return restore_chunk(self, c, inputs)

    def _run_chunk(self, c: int) -> dict[str, np.ndarray]:
        import jax

        from jaxrl.workflow.checkpoint import save_tree
        from jaxrl.workflow.runs import save_npz

        seg = self.seg
        inputs = seg.inputs(c)
        n = inputs.num_valid
        self.runs = np.asarray(inputs.runs)
        self.config_ids = self.runs // self.spec.num_seeds
        t0, c0 = time.perf_counter(), self._compile_total()
        prior = 0.0
        if self.spec.fused:
            if self.progress:
                self.progress.start_chunk(c)
            if self.main:  # (process 0 owns metrics.csv)
                self.log.truncate(self.committed)
            carry, metrics = seg.run_fused(inputs)
            self._mark_train_start()
            history = {k: v[:n] for k, v in fetch(metrics).items()}
            self.committed = self._append(c, history, 0, seg.chunk_num_updates(c))
            if self.tb:
                self.tb.log(history, self.config_ids, 0)
        else:
            carry, history, start = None, {}, 0
            restored = self._restore(c, inputs)
            if restored is not None:
                carry, history, meta = restored
                start = int(meta["updates_done"])
                prior = float(meta.get("train_s", 0.0))
                self.committed = int(meta.get("metrics_bytes", self.committed))
            if self.main:  # (process 0 owns metrics.csv)
                self.log.truncate(self.committed)
            if carry is None:
                carry = seg.init(inputs)
            if self.progress:
                steps = history["env_steps"][:, -1].sum() if start and "env_steps" in history else 0
                self.progress.start_chunk(c, start, float(steps))
            self._chunk_clock = (t0, c0, prior)
            carry = self._segments(c, inputs, carry, history, start)
        elapsed = self._chunk_elapsed((t0, c0, 0.0))  # this launch's time on the chunk
        self.timing["train_s"] += elapsed
        self.chunk_train_s[c] = prior + elapsed
        if self.progress:
            self.progress.finish_chunk()
        if self.opts.save_final:  # the real runs only (no padding)
            if n < seg.plan.chunk_size:
                carry = jax.jit(lambda t: jax.tree.map(lambda x: x[:n], t))(carry)
            save_tree(self.rd.final_dir(c).absolute(), carry)
        if self.main:
            extra = {
                "_fingerprint": np.asarray(self.fingerprint),
                "_train_s": np.asarray(self.chunk_train_s[c]),
                "_metrics_bytes": np.asarray(self.committed),
            }
            save_npz(self.rd.chunk_file(c), {**history, **extra})
        return history

    def _chunk_elapsed(self, clock) -> float:
        t0, c0, prior = clock
        return prior + time.perf_counter() - t0 - (self._compile_total() - c0)

    def _append(self, c: int, history: dict, start: int, stop: int) -> int:
        """Append updates ``start + 1 .. stop`` of chunk ``c`` to ``metrics.csv`` (process 0);
        returns the committed size (computed the same on every process)."""
        from jaxrl.cli.outputs import block
        from jaxrl.workflow.runs import csv_rows, to_csv

        columns = block(self, self.runs, history, start, stop)
        text = (to_csv(columns) if self.committed == 0 else csv_rows(columns)).encode()
        committed = self.committed + len(text)
        if self.main and self.log.append(columns) != committed:
            raise RuntimeError(f"{self.log.path} does not hold the {committed} bytes expected")
        return committed

    def _segments(self, c, inputs, carry, history, start):
        seg, k, u = self.seg, self.spec.segment_updates, self.seg.chunk_num_updates(c)
        pending = None
        for s in range(start, u, k):
            length = min(k, u - s)
            new_carry, metrics = seg.run(carry, inputs, s, length)  # dispatched, not waited on
            if pending is None:  # the checkpoints' library, while the device works
                _import_in_background("orbax.checkpoint")
            self._mark_train_start()
            if pending is not None:
                self._after_segment(c, inputs, history, *pending)
            pending, carry = (s, length, new_carry, metrics), new_carry
        if pending is not None:
            self._after_segment(c, inputs, history, *pending)
        return carry

    def _after_segment(self, c, inputs, history, s, length, carry, metrics):
        n, u = inputs.num_valid, self.seg.chunk_num_updates(c)
        host = {k: v[:n] for k, v in fetch(metrics).items()}  # (waits for segment s)
        for k, v in host.items():
            history[k] = np.concatenate([history[k], v], axis=1) if k in history else v
        done = s + length
        self._pet(f"chunk {c}, after update {done}")
        self.committed = self._append(c, history, s, done)
        if self.progress:
            steps = float(host["env_steps"][:, -1].mean()) if "env_steps" in host else 0.0
            ret = host.get("episode_return")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                last = float(np.nanmean(ret[:, -1])) if ret is not None else math.nan
            self.progress.report(done, steps, last)
        if self.tb:
            self.tb.log(host, self.config_ids, s)
        self.units_done += 1
        index = done // self.spec.segment_updates
        must = done == u or self.stopping()  # the chunk's end, or --stop-after
        # A due checkpoint is skipped while the previous one is still being written: the run
        # never waits for the disk (which segments are saved does not change the results).
        # (With several processes every one must take the same decision: they wait instead.)
        ckpt = self._checkpointer()
        busy = self.single_process and ckpt is not None and ckpt.busy()
        if must or (index % self.opts.checkpoint_every == 0 and not busy):
            t = time.perf_counter()
            meta = {
                "chunk": c,
                "updates_done": done,
                "fingerprint": self.fingerprint,
                "metrics_bytes": self.committed,
                "train_s": self._chunk_elapsed(self._chunk_clock),
            }
            if ckpt is None:
                from jaxrl.workflow.checkpoint import Checkpointer

                self.ckpt = ckpt = Checkpointer(
                    self.rd.checkpoints, self.opts.keep_checkpoints, asynchronous=True
                )
            ckpt.save(self._step(c, done), carry, history, meta)
            if must:
                ckpt.wait()
            self.timing["checkpoint_s"] += time.perf_counter() - t
            self.checkpoints_written += 1
        if self.stopping() and done < u:
            raise _Stopped

    def _compile_total(self) -> float:
        return sum(self.seg.lower_seconds.values()) + sum(self.seg.compile_seconds.values())


def train(req: TrainRequest, stream=None) -> dict[str, Any]:
    return Driver(req, stream).run()


__all__ = [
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
