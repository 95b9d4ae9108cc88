"""The training driver behind ``jaxrl train``: segments, checkpoints, resume, outputs.

Each chunk of the seeds x grid batch (:class:`~jaxrl.sweep.SegmentedSweep`; a chunk never
mixes two structural groups) is trained ``segment_updates`` updates per jitted call. Calls
are pipelined: the next segment is dispatched before the host fetches the previous one's
metrics, appends them to ``metrics.csv``, reports progress and checkpoints its carry, so the
host work overlaps device work. A finished chunk leaves its metrics (``chunks/chunk_NNNN.npz``)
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
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from jaxrl.cli.args import RunOptions, TrainRequest

try:  # the clock starts when the process does (imports included), where psutil can tell
    import psutil

    PROCESS_START = psutil.Process().create_time()
except Exception:  # pragma: no cover
    PROCESS_START = time.time()

NONFINITE = "nonfinite"  # the sweep's per-update divergence flag (jaxrl.sweep)


def compile_cache_dir() -> Path:
    env = os.environ.get("JAXRL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxrl" / "jax"


def setup_jax(opts: RunOptions, stream=None) -> str | None:
    """Multi-host initialisation and the persistent compilation cache; call before any JAX
    computation. Returns the cache directory in use (``None``: off). A cache directory that
    cannot be written is a warning: the run goes on without the persistent cache."""
    import jax

    from jaxrl.cli.multihost import initialize

    initialize(opts)
    if not opts.compile_cache:
        if jax.config.jax_compilation_cache_dir:  # set through JAX's own variables
            jax.config.update("jax_enable_compilation_cache", False)
        return None
    path = os.environ.get("JAXRL_CACHE_DIR") or jax.config.jax_compilation_cache_dir
    path = path or str(compile_cache_dir())
    try:
        from jaxrl.cli.preflight import check_writable

        Path(path).mkdir(parents=True, exist_ok=True)
        check_writable(Path(path), "the compilation cache")
    except (OSError, ValueError) as exc:
        print(
            f"jaxrl: warning: compilation cache {path} is not usable ({exc}); running without "
            "the persistent cache (set JAXRL_CACHE_DIR to a writable folder, or "
            "--no-compile-cache)",
            file=stream or sys.stderr,
        )
        if jax.config.jax_compilation_cache_dir:
            jax.config.update("jax_enable_compilation_cache", False)
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def make_env(name: str, kwargs: dict[str, Any]):
    import envs

    try:
        return envs.make(name, **kwargs)
    except TypeError as exc:
        raise ValueError(
            f"Environment {name!r} does not take these keyword arguments: {exc}"
        ) from None


def make_trainer_fn(spec):
    """``config -> Trainer`` of the spec's learner on its environment, with the greedy-policy
    evaluation of ``spec.eval_every`` wrapped around it (:func:`jaxrl.evaluate.with_evaluation`)."""
    from jaxrl.cli.args import resolve_algorithm

    algo = resolve_algorithm(spec.algo)
    env, env_params = make_env(spec.env, spec.env_kwargs)
    if not spec.eval_every:
        return lambda cfg: algo.make_train(cfg, env, env_params)
    from jaxrl.evaluate import with_evaluation

    make_policy = policy_maker(algo)

    def make(cfg):
        trainer = algo.make_train(cfg, env, env_params)
        act = make_policy(cfg, env, env_params)
        return with_evaluation(trainer, act, env, env_params, spec.eval_every, spec.eval_episodes)

    return make


def policy_maker(algo):
    make_policy = getattr(algo, "make_policy", None) or getattr(algo.module, "make_policy", None)
    if make_policy is None:
        raise ValueError(
            f"--algo {algo.name} has no make_policy(config, env, env_params), which evaluation "
            "needs"
        )
    return make_policy


def base_config(spec):
    from jaxrl.cli.args import config_from_dict, resolve_algorithm

    return config_from_dict(resolve_algorithm(spec.algo).config_cls, spec.config, "config.yaml")


def build_sweep(spec, config, progress=None, progress_interval: int = 0):
    from jaxrl.sweep import SegmentedSweep

    return SegmentedSweep(
        make_trainer_fn(spec),
        config,
        spec.grid,
        spec.num_seeds,
        spec.seed,
        spec.chunk_size,
        progress=progress,
        progress_interval=progress_interval,
    )


def auto_segment_updates(num_updates: int, segments: int = 20) -> int:
    return max(1, math.ceil(num_updates / segments))


def _labels(grid: dict[str, tuple]) -> list[str]:
    import itertools

    from jaxrl.summary import format_value

    points = list(itertools.product(*grid.values()))
    return [
        ",".join(f"{n}={format_value(v)}" for n, v in zip(grid, p, strict=True)) or "all"
        for p in points
    ]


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
        from jaxrl.runs import MetricsLog, RunDir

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
        from jaxrl.cli.preflight import check_writable
        from jaxrl.run_dir import LOCK

        rd = self.rd
        if self.req.resume:
            if not rd.path.is_dir():
                raise ValueError(f"--resume {rd.path}: no such run directory")
            for path in (rd.path, rd.checkpoints, rd.chunks, rd.final, rd.plots):
                if path.is_dir():
                    check_writable(path, "the run directory" if path == rd.path else "folder")
            return
        check_writable(rd.path, "the run directory")
        contents = [p.name for p in rd.path.iterdir()] if rd.path.is_dir() else []
        if not [name for name in contents if name != LOCK]:
            return
        if not self.opts.overwrite:
            raise ValueError(
                f"Run directory {rd.path} already exists: continue it with --resume "
                f"{rd.path}, replace it with --overwrite, or pick another --run-dir"
            )
        if not rd.is_run_dir():
            raise ValueError(
                f"--overwrite refuses to delete {rd.path}: not a jaxrl run directory (no "
                ".jaxrl-run marker)"
            )
        foreign = rd.foreign_files()
        if foreign:
            raise ValueError(
                f"--overwrite refuses to delete {rd.path}: it holds files jaxrl did not write: "
                f"{', '.join(foreign)}"
            )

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
        if not self.rd.summary.is_file():
            return None
        try:
            summary = json.loads(self.rd.summary.read_text())
        except ValueError:
            return None
        if not summary.get("complete") or summary.get("fingerprint") != self.spec.fingerprint():
            return None
        from jaxrl.summary import format_summary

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
        from jaxrl.cli.preflight import format_bytes, memory_per_chunk
        from jaxrl.progress import CompileTicker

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
        memory = memory_per_chunk(seg)
        self.say(
            f"[jaxrl] {seg.plan.num_chunks} chunk(s) of up to {chunk} runs"
            + (f"; device memory per chunk {format_bytes(memory)}" if memory else "")
        )

    def _write_dir(self) -> None:
        from jaxrl.runs import environment_info, write_json

        rd = self.rd
        if self.req.resume or not self.main:
            return
        if rd.is_run_dir() or rd.foreign_files():
            rd.remove_contents()  # checked in _check_dir: only what jaxrl wrote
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
        from jaxrl.progress import Progress, TensorBoardLogger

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
            TensorBoardLogger(str(self.rd.tensorboard), _labels(plan.grid))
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
        """A resumed run's checkpoints and chunk files must come from this configuration."""
        from jaxrl.checkpoint import CheckpointError

        fp = self.spec.fingerprint()
        ckpt = self._checkpointer()
        if ckpt is None:
            return
        for step in reversed(ckpt.steps()):
            try:
                meta = ckpt.read_meta(step)
            except CheckpointError:
                continue  # damaged: the chunk's restore falls back past it
            if meta.get("fingerprint") != fp:
                raise CheckpointError(
                    f"Checkpoint {self.rd.checkpoints / str(step)} was written by a different "
                    f"run configuration (fingerprint {meta.get('fingerprint')}, this run {fp}); "
                    "start a new run directory"
                )
            return

    def _checkpointer(self):
        """The run's checkpoint manager, created with the folder at the first save (so an
        existing but empty ``checkpoints/`` means checkpoints were lost)."""
        from jaxrl.checkpoint import Checkpointer

        if self.spec.fused:
            return None
        if self.ckpt is None and self.rd.checkpoints.is_dir():
            self.ckpt = Checkpointer(
                self.rd.checkpoints, self.opts.keep_checkpoints, asynchronous=True
            )
        return self.ckpt

    def _load_chunk(self, c: int) -> dict[str, np.ndarray]:
        from jaxrl.runs import load_npz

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
        """``(carry, history, meta)`` of the latest readable checkpoint of chunk ``c``, or
        ``None`` to start the chunk afresh; a damaged checkpoint falls back to the one before
        (with a warning, the damaged one is moved aside)."""
        from jaxrl.checkpoint import CheckpointError

        ckpt = self._checkpointer()
        if ckpt is None:
            return None
        steps = ckpt.steps()
        if not steps:
            if any("tmp" in p.name for p in self.rd.checkpoints.iterdir()):
                return None  # the first save was interrupted: nothing was lost
            raise CheckpointError(
                f"{self.rd.checkpoints} is empty, but this run wrote checkpoints there: its "
                f"progress is lost. Start again with --overwrite (or delete "
                f"{self.rd.checkpoints} to restart chunk {c} from update 0)"
            )
        for step in reversed(steps):
            try:
                meta = ckpt.read_meta(step)
                if meta.get("chunk") != c:
                    return None  # the latest is of a finished chunk: start this one
                carry, history, meta = ckpt.restore(self.seg.abstract_carry(inputs), step)
                return carry, history, meta
            except CheckpointError as exc:
                earlier = [s for s in steps if s < step]
                print(
                    f"jaxrl: warning: {exc} Falling back to "
                    + (f"checkpoint {earlier[-1]}." if earlier else "the start of the chunk."),
                    file=self.stream,
                )
                if self.main:  # (one process renames; the others see it after the barrier)
                    ckpt.set_aside(step)
                self._sync(f"set aside checkpoint {step}")
        if self.rd.finished_chunks() or c == 0:
            return None
        raise CheckpointError(f"No readable checkpoint of chunk {c} in {self.rd.checkpoints}")

    def _run_chunk(self, c: int) -> dict[str, np.ndarray]:
        import jax

        from jaxrl.checkpoint import save_tree
        from jaxrl.runs import save_npz
        from jaxrl.sweep import to_host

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
            self.log.truncate(self.committed)
            carry, metrics = seg.run_fused(inputs)
            self._mark_train_start()
            history = {k: to_host(v)[:n] for k, v in metrics.items()}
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
            self.log.truncate(self.committed)
            if carry is None:
                carry = seg.init(inputs)
            if self.progress:
                steps = history["env_steps"][:, -1].sum() if start and "env_steps" in history else 0
                self.progress.start_chunk(c, start, float(steps))
            self._chunk_clock = (t0, c0, prior)
            carry = self._segments(c, inputs, carry, history, start)
        self.timing["train_s"] += self._chunk_elapsed((t0, c0, 0.0))
        self.chunk_train_s[c] = prior + self._chunk_elapsed((t0, c0, 0.0))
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
        from jaxrl.runs import csv_rows, to_csv

        columns = block(self, self.runs, history, start, stop)
        text = (to_csv(columns) if self.committed == 0 else csv_rows(columns)).encode()
        if self.main:
            size = self.log.append(columns)
            if size != self.committed + len(text):
                raise RuntimeError(f"{self.log.path} has {size} bytes, expected "
                                   f"{self.committed + len(text)}")  # fmt: skip
        return self.committed + len(text)

    def _segments(self, c, inputs, carry, history, start):
        seg, k, u = self.seg, self.spec.segment_updates, self.seg.chunk_num_updates(c)
        pending = None
        for s in range(start, u, k):
            length = min(k, u - s)
            new_carry, metrics = seg.run(carry, inputs, s, length)  # dispatched, not waited on
            self._mark_train_start()
            if pending is not None:
                self._after_segment(c, inputs, history, *pending)
            pending, carry = (s, length, new_carry, metrics), new_carry
        if pending is not None:
            self._after_segment(c, inputs, history, *pending)
        return carry

    def _after_segment(self, c, inputs, history, s, length, carry, metrics):
        from jaxrl.sweep import to_host

        n, u = inputs.num_valid, self.seg.chunk_num_updates(c)
        host = {k: to_host(v)[:n] for k, v in metrics.items()}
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
                from jaxrl.checkpoint import Checkpointer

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
    "base_config",
    "build_sweep",
    "compile_cache_dir",
    "make_trainer_fn",
    "setup_jax",
    "train",
]
