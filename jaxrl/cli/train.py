"""The training driver behind ``jaxrl train``: segments, checkpoints, resume, outputs.

Each chunk of the seeds x grid batch (:class:`~jaxrl.sweep.SegmentedSweep`) is trained
``segment_updates`` updates per jitted call. Calls are pipelined: the next segment is
dispatched before the host fetches the previous one's metrics, reports progress and
checkpoints its carry, so the host work overlaps device work. A finished chunk leaves its
metrics (``chunks/chunk_NNNN.npz``) and final carry (``final/chunk_NNNN``); a resumed run skips
finished chunks and restores the chunk in progress from its latest checkpoint, then runs the
same compiled programs on the same inputs, so it ends with the same bits as an uninterrupted
run on the same device.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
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


def compile_cache_dir() -> Path:
    env = os.environ.get("JAXRL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxrl" / "jax"


def setup_jax(opts: RunOptions) -> str | None:
    """Multi-host initialisation and the persistent compilation cache; call before any JAX
    computation. Returns the cache directory in use (``None``: off)."""
    import jax

    if opts.coordinator_address or opts.num_processes or os.environ.get("JAX_COORDINATOR_ADDRESS"):
        jax.distributed.initialize(
            coordinator_address=opts.coordinator_address,
            num_processes=opts.num_processes,
            process_id=opts.process_id,
        )
    if not opts.compile_cache:
        if jax.config.jax_compilation_cache_dir:  # set through JAX's own variables
            jax.config.update("jax_enable_compilation_cache", False)
        return None
    path = jax.config.jax_compilation_cache_dir or str(compile_cache_dir())
    Path(path).mkdir(parents=True, exist_ok=True)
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


def build_sweep(spec, config, progress=None, progress_interval: int = 0):
    from jaxrl.cli.args import resolve_algorithm
    from jaxrl.sweep import SegmentedSweep

    algo = resolve_algorithm(spec.algo)
    env, env_params = make_env(spec.env, spec.env_kwargs)
    return SegmentedSweep(
        lambda cfg: algo.make_train(cfg, env, env_params),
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

    points = list(itertools.product(*grid.values()))
    return [",".join(f"{n}={v:g}" for n, v in zip(grid, p, strict=True)) or "all" for p in points]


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

        from jaxrl.runs import RunDir

        self.req, self.spec, self.opts = req, req.spec, req.options
        self.stream = stream or sys.stderr
        self.verbose = verbose
        self.rd = RunDir(req.run_dir)
        self.main = jax.process_index() == 0
        self.single_process = jax.process_count() == 1
        if sweep is None:
            forward = _Forward() if self.opts.progress else None
            sweep = build_sweep(self.spec, req.config, forward)
        self.seg = sweep
        self.forward = sweep.progress if isinstance(sweep.progress, _Forward) else _Forward()
        self.timing = {"checkpoint_s": 0.0, "train_s": 0.0}
        self.train_start: float | None = None
        self.units_done = 0  # segments (fused: chunks) run by this launch, for --stop-after
        self.checkpoints_written = 0

    # -- setup -----------------------------------------------------------------------------
    def _resolve(self):
        """Fix segment length and chunk size (compiling the main program) into the spec."""
        seg, spec, opts = self.seg, self.spec, self.opts
        u = seg.num_updates
        k = None if spec.fused else min(spec.segment_updates or auto_segment_updates(u), u)
        interval = opts.progress_interval
        if interval is None:
            interval = max(1, u // 100) if spec.fused else 0
        seg.progress_interval = interval if opts.progress else 0
        stored_chunk = spec.chunk_size
        if self.req.resume:  # check the checkpoints before compiling anything
            self._check_checkpoint(dataclasses.replace(spec, segment_updates=k).fingerprint())
        chunk = seg.fit_chunk_size(k)
        if self.req.resume and stored_chunk is not None and chunk != stored_chunk:
            raise ValueError(
                f"{self.rd.path} was run with chunk_size {stored_chunk}, which is not a "
                f"multiple of the {seg.sharding.mesh.devices.size} devices here"
            )
        self.spec = dataclasses.replace(spec, segment_updates=k, chunk_size=chunk)
        self.fingerprint = self.spec.fingerprint()

    def _check_checkpoint(self, fingerprint: str) -> None:
        from jaxrl.checkpoint import Checkpointer, CheckpointError

        if self.spec.fused or not self.rd.checkpoints.is_dir():
            return
        ckpt = Checkpointer(self.rd.checkpoints, None)
        step = ckpt.latest_step()
        meta = ckpt.read_meta(step) if step is not None else {}
        ckpt.close()
        if step is not None and meta.get("fingerprint") != fingerprint:
            raise CheckpointError(
                f"Checkpoint {self.rd.checkpoints / str(step)} was written by a different run "
                f"configuration (fingerprint {meta.get('fingerprint')}, this run {fingerprint}); "
                "start a new run directory"
            )

    def _check_dir(self):
        rd = self.rd
        if self.req.resume or not (rd.path.exists() and any(rd.path.iterdir())):
            return
        if not self.opts.overwrite:
            raise ValueError(
                f"Run directory {rd.path} already exists: continue it with --resume "
                f"{rd.path}, replace it with --overwrite, or pick another --run-dir"
            )
        if not rd.config.is_file():
            raise ValueError(f"--overwrite refuses to delete {rd.path}: not a run directory")

    def _write_dir(self):
        from jaxrl.runs import environment_info, write_json

        rd = self.rd
        if self.req.resume or not self.main:
            return
        if rd.path.exists():
            shutil.rmtree(rd.path)
        rd.path.mkdir(parents=True)
        rd.write_spec(self.spec)
        write_json(rd.environment, environment_info())

    def _sync(self, name: str) -> None:
        """Barrier across processes (multi-host: the run directory is shared)."""
        if not self.single_process:
            from jax.experimental import multihost_utils

            multihost_utils.sync_global_devices(f"jaxrl:{name}")

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        from jaxrl.checkpoint import Checkpointer
        from jaxrl.progress import Progress, TensorBoardLogger

        t_begin = time.perf_counter()
        self._check_dir()
        self._resolve()
        self._write_dir()
        self._sync("run directory ready")
        seg, plan = self.seg, self.seg.plan
        runs = [sl.stop - sl.start for _, sl in plan.chunk_slices()]
        self.progress = (
            Progress(seg.num_updates, runs, stream=self.stream)
            if self.opts.progress and self.main
            else None
        )
        self.forward.target = self.progress
        self.tb = (
            TensorBoardLogger(str(self.rd.tensorboard), _labels(plan.grid))
            if self.opts.tensorboard and self.main
            else None
        )
        self.ckpt = (
            None
            if self.spec.fused
            else Checkpointer(self.rd.checkpoints, self.opts.keep_checkpoints, asynchronous=True)
        )
        finished = self.rd.finished_chunks()
        results = {}
        try:
            for c, sl in plan.chunk_slices():
                if c in finished:
                    results[c] = self._load_chunk(c)
                    if self.progress:
                        self.progress.start_chunk(c)
                        self.progress.finish_chunk()
                    continue
                results[c] = self._run_chunk(c, sl)
                self.units_done += int(self.spec.fused)
                if self.stopping() and c < plan.num_chunks - 1:
                    raise _Stopped
        except _Stopped:
            if self.main and self.verbose:
                print(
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
        return self._finish(results)

    def _load_chunk(self, c: int) -> dict[str, np.ndarray]:
        from jaxrl.runs import load_npz

        data = load_npz(self.rd.chunk_file(c))
        fp = str(data.pop("_fingerprint", ""))
        if fp != self.fingerprint:
            raise ValueError(
                f"{self.rd.chunk_file(c)} was written by a different run configuration "
                f"(fingerprint {fp or 'missing'}, this run {self.fingerprint})"
            )
        return data

    def stopping(self) -> bool:
        return self.opts.stop_after is not None and self.units_done >= self.opts.stop_after

    def _mark_train_start(self):
        if self.train_start is None:
            self.train_start = time.time()

    def _run_chunk(self, c: int, sl: slice) -> dict[str, np.ndarray]:
        import jax

        from jaxrl.checkpoint import save_tree
        from jaxrl.runs import save_npz
        from jaxrl.sweep import to_host

        seg = self.seg
        inputs = seg.inputs(c)
        n = inputs.num_valid
        self.config_ids = np.arange(sl.start, sl.stop) // self.spec.num_seeds
        t0, c0 = time.perf_counter(), self._compile_total()
        if self.spec.fused:
            if self.progress:
                self.progress.start_chunk(c)
            carry, metrics = seg.run_fused(inputs)
            self._mark_train_start()
            history = {k: to_host(v)[:n] for k, v in metrics.items()}
            if self.tb:
                self.tb.log(history, self.config_ids, 0)
        else:
            carry, history, start = None, {}, 0
            step = self.ckpt.latest_step()
            if step is not None:
                self._check_checkpoint(self.fingerprint)
                meta = self.ckpt.read_meta(step)
                if meta.get("chunk") == c:
                    carry, history, meta = self.ckpt.restore(seg.abstract_carry(inputs), step)
                    start = int(meta["updates_done"])
            if carry is None:
                carry = seg.init(inputs)
            if self.progress:
                steps = history["env_steps"][:, -1].sum() if start and "env_steps" in history else 0
                self.progress.start_chunk(c, start, float(steps))
            carry = self._segments(c, inputs, carry, history, start)
        self.timing["train_s"] += time.perf_counter() - t0 - (self._compile_total() - c0)
        if self.progress:
            self.progress.finish_chunk()
        if self.opts.save_final:  # the real runs only (no padding)
            if n < seg.plan.chunk_size:
                carry = jax.jit(lambda t: jax.tree.map(lambda x: x[:n], t))(carry)
            save_tree(self.rd.final_dir(c).absolute(), carry)
        if self.main:
            save_npz(
                self.rd.chunk_file(c), {**history, "_fingerprint": np.asarray(self.fingerprint)}
            )
        return history

    def _segments(self, c, inputs, carry, history, start):
        seg, k, u = self.seg, self.spec.segment_updates, self.seg.num_updates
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

        n, u = inputs.num_valid, self.seg.num_updates
        host = {k: to_host(v)[:n] for k, v in metrics.items()}
        for k, v in host.items():
            history[k] = np.concatenate([history[k], v], axis=1) if k in history else v
        done = s + length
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
        busy = self.single_process and self.ckpt.busy()
        if must or (index % self.opts.checkpoint_every == 0 and not busy):
            t = time.perf_counter()
            meta = {"chunk": c, "updates_done": done, "fingerprint": self.fingerprint}
            self.ckpt.save(c * u + done, carry, history, meta)
            if must:
                self.ckpt.wait()
            self.timing["checkpoint_s"] += time.perf_counter() - t
            self.checkpoints_written += 1
        if self.stopping() and done < u:
            raise _Stopped

    def _compile_total(self) -> float:
        return sum(self.seg.lower_seconds.values()) + sum(self.seg.compile_seconds.values())

    # -- outputs ---------------------------------------------------------------------------
    def _finish(self, results: dict[int, dict[str, np.ndarray]]) -> dict[str, Any]:
        from jaxrl.runs import format_summary, summarize, tidy_metrics, write_json

        plan = self.seg.plan
        names = sorted(set.intersection(*(set(r) for r in results.values())))
        flat = {k: np.concatenate([results[c][k] for c in sorted(results)]) for k in names}
        columns = tidy_metrics(plan.grid, plan.num_seeds, flat)
        grid_names = tuple(plan.grid)
        rows = summarize(columns, grid_names)
        total_steps = float(flat["env_steps"][:, -1].sum()) if "env_steps" in flat else math.nan
        t = self.timing
        timing = {
            "lower_s": dict(self.seg.lower_seconds),
            "compile_s": dict(self.seg.compile_seconds),
            "compile_total_s": self._compile_total(),
            "train_s": t["train_s"],
            "checkpoint_s": t["checkpoint_s"],
            "checkpoints_written": self.checkpoints_written,
            "wall_s": t["wall_s"],
            "process_start_to_train_start_s": (
                self.train_start - PROCESS_START if self.train_start else None
            ),
        }
        summary = {
            "algo": self.spec.algo,
            "env": self.spec.env,
            "fingerprint": self.fingerprint,
            "num_updates": self.seg.num_updates,
            "num_runs": plan.total,
            "num_chunks": plan.num_chunks,
            "chunk_size": plan.chunk_size,
            "segment_updates": self.spec.segment_updates,
            "fused": self.spec.fused,
            "progress_interval": self.seg.progress_interval,
            "resumed": self.req.resume,
            "complete": True,
            "metric": "episode_return",
            "final_fraction": 0.1,
            "configs": rows,
            "env_steps": total_steps,
            "env_steps_per_s": total_steps / t["train_s"] if t["train_s"] > 0 else None,
            "timing": timing,
        }
        if self.main:
            self.rd.write_metrics(columns)
            write_json(self.rd.summary, summary)
            if self.opts.plots and "episode_return" in columns:
                from jaxrl.plotting import plot_runs

                plot_runs([self.rd.path])
        if self.main and self.verbose:
            print(format_summary(rows, grid_names, "episode_return"))
            sps = summary["env_steps_per_s"]
            print(
                f"compile {timing['compile_total_s']:.2f}s, train {t['train_s']:.2f}s, "
                f"checkpoints {t['checkpoint_s']:.2f}s"
                + (f", {sps:.4g} env steps/s" if sps else "")
                + f"; run directory {self.rd.path}"
            )
        return summary


def train(req: TrainRequest, stream=None) -> dict[str, Any]:
    return Driver(req, stream).run()


__all__ = [
    "Driver",
    "auto_segment_updates",
    "build_sweep",
    "compile_cache_dir",
    "setup_jax",
    "train",
]
