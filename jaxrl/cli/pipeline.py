"""The segment loop of ``jaxrl train``: a chunk's jitted segments and the host work behind them.

The next segment is dispatched before the host fetches the previous one's metrics (one
``jax.device_get``), appends them to ``metrics.csv``, reports progress and checkpoints its
carry (the save runs on a worker thread; a due checkpoint is skipped while the previous one is
still being written), so the host work overlaps device work. A finished chunk leaves its
metrics (``chunks/chunk_NNNN.npz``) and final carry (``final/chunk_NNNN``). Functions of a
:class:`jaxrl.cli.train.Driver`.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from typing import Any

import numpy as np


class Stopped(Exception):
    """--stop-after reached (the run is checkpointed)."""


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


def import_in_background(name: str) -> None:
    """Start importing module ``name`` on a thread (overlapping device work); whoever imports
    it next waits for that import to finish."""
    import importlib
    import threading

    if name not in sys.modules:
        threading.Thread(target=importlib.import_module, args=(name,), daemon=True).start()


def load_chunk(driver, c: int) -> dict[str, np.ndarray]:
    """The history ``{name: [runs, updates]}`` of finished chunk ``c`` (from its npz file)."""
    from jaxrl.workflow.runs import load_npz

    data = load_npz(driver.rd.chunk_file(c))
    fp = str(data.pop("_fingerprint", ""))
    if fp != driver.fingerprint:
        raise ValueError(
            f"{driver.rd.chunk_file(c)} was written by a different run configuration "
            f"(fingerprint {fp or 'missing'}, this run {driver.fingerprint})"
        )
    driver.chunk_train_s[c] = float(data.pop("_train_s", 0.0))
    driver.committed = int(data.pop("_metrics_bytes", driver.committed))
    return data


def step(driver, c: int, done: int) -> int:
    """Checkpoint step of ``done`` updates into chunk ``c``: unique across chunks."""
    return sum(driver.seg.chunk_num_updates(i) for i in range(c)) + done


def run_chunk(driver, c: int) -> dict[str, np.ndarray]:
    """Train chunk ``c`` (fused, or segment by segment from its latest checkpoint); save its
    final carry (``--save-final``) and its history; returns the history."""
    import jax

    from jaxrl.workflow.checkpoint import save_tree
    from jaxrl.workflow.runs import save_npz

    seg = driver.seg
    inputs = seg.inputs(c)
    n = inputs.num_valid
    driver.runs = np.asarray(inputs.runs)
    driver.config_ids = driver.runs // driver.spec.num_seeds
    t0, c0 = time.perf_counter(), driver._compile_total()
    prior = 0.0
    if driver.spec.fused:
        if driver.main:  # (process 0 owns metrics.csv)
            driver.log.truncate(driver.committed)
        if driver.progress:
            driver.progress.start_chunk(c)
            driver.progress.start_clock(driver._compile_total)
        carry, metrics = seg.run_fused(inputs)
        driver._mark_train_start()
        history = {k: v[:n] for k, v in fetch(metrics).items()}
        driver.committed = driver._append(c, history, 0, seg.chunk_num_updates(c))
        if driver.tb:
            driver.tb.log(history, driver.config_ids, 0)
    else:
        carry, history, start = None, {}, 0
        restored = driver._restore(c, inputs)
        if restored is not None:
            carry, history, meta = restored
            start = int(meta["updates_done"])
            prior = float(meta.get("train_s", 0.0))
            driver.committed = int(meta.get("metrics_bytes", driver.committed))
        if driver.main:  # (process 0 owns metrics.csv)
            driver.log.truncate(driver.committed)
        if carry is None:
            carry = seg.init(inputs)
        if driver.progress:
            steps = history["env_steps"][:, -1].sum() if start and "env_steps" in history else 0
            driver.progress.start_chunk(c, start, float(steps))
            driver.progress.start_clock(driver._compile_total)  # (the first segment is timed)
        driver._chunk_clock = (t0, c0, prior)
        carry = driver._segments(c, inputs, carry, history, start)
    elapsed = driver._chunk_elapsed((t0, c0, 0.0))  # this launch's time on the chunk
    driver.timing["train_s"] += elapsed
    driver.chunk_train_s[c] = prior + elapsed
    if driver.progress:
        driver.progress.finish_chunk()
    if driver.opts.save_final:  # the real runs only (no padding)
        if n < seg.plan.chunk_size:
            carry = jax.jit(lambda t: jax.tree.map(lambda x: x[:n], t))(carry)
        save_tree(driver.rd.final_dir(c).absolute(), carry)
    if driver.main:
        extra = {
            "_fingerprint": np.asarray(driver.fingerprint),
            "_train_s": np.asarray(driver.chunk_train_s[c]),
            "_metrics_bytes": np.asarray(driver.committed),
        }
        save_npz(driver.rd.chunk_file(c), {**history, **extra})
    return history


def chunk_elapsed(driver, clock) -> float:
    """Training seconds on a chunk since ``clock = (t0, compile_total_0, prior)``, less the
    compile time spent meanwhile, plus ``prior`` (earlier launches)."""
    t0, c0, prior = clock
    return prior + time.perf_counter() - t0 - (driver._compile_total() - c0)


def append(driver, c: int, history: dict, start: int, stop: int) -> int:
    """Append updates ``start + 1 .. stop`` of chunk ``c`` to ``metrics.csv`` (process 0);
    returns the committed size (computed the same on every process)."""
    from jaxrl.cli.outputs import block
    from jaxrl.workflow.runs import csv_rows, to_csv

    columns = block(driver, driver.runs, history, start, stop)
    text = (to_csv(columns) if driver.committed == 0 else csv_rows(columns)).encode()
    committed = driver.committed + len(text)
    if driver.main and driver.log.append(columns, text) != committed:  # (formatted once)
        raise RuntimeError(f"{driver.log.path} does not hold the {committed} bytes expected")
    return committed


def segments(driver, c, inputs, carry, history, start):
    """Run chunk ``c``'s segments from update ``start``, each dispatched before the host work
    of the one before (:func:`after_segment`); returns the final carry."""
    seg, k, u = driver.seg, driver.spec.segment_updates, driver.seg.chunk_num_updates(c)
    pending = None
    for s in range(start, u, k):
        length = min(k, u - s)
        new_carry, metrics = seg.run(carry, inputs, s, length)  # dispatched, not waited on
        if pending is None:  # the checkpoints' library, while the device works
            import_in_background("orbax.checkpoint")
        driver._mark_train_start()
        if pending is not None:
            driver._after_segment(c, inputs, history, *pending)
        pending, carry = (s, length, new_carry, metrics), new_carry
    if pending is not None:
        driver._after_segment(c, inputs, history, *pending)
    return carry


def after_segment(driver, c, inputs, history, s, length, carry, metrics):
    """The host work of segment ``s``: fetch its metrics into ``history``, append them to
    ``metrics.csv``, report progress, checkpoint when due; raises :class:`Stopped`."""
    n, u = inputs.num_valid, driver.seg.chunk_num_updates(c)
    host = {k: v[:n] for k, v in fetch(metrics).items()}  # (waits for segment s)
    for k, v in host.items():
        history[k] = np.concatenate([history[k], v], axis=1) if k in history else v
    done = s + length
    driver._pet(f"chunk {c}, after update {done}")
    driver.committed = driver._append(c, history, s, done)
    if driver.progress:
        steps = float(host["env_steps"][:, -1].mean()) if "env_steps" in host else 0.0
        ret = host.get("episode_return")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            last = float(np.nanmean(ret[:, -1])) if ret is not None else math.nan
        driver.progress.report(done, steps, last)
    if driver.tb:
        driver.tb.log(host, driver.config_ids, s)
    driver.units_done += 1
    index = done // driver.spec.segment_updates
    must = done == u or driver.stopping()  # the chunk's end, or --stop-after
    # A due checkpoint is skipped while the previous one is still being written: the run
    # never waits for the disk (which segments are saved does not change the results).
    # (With several processes every one must take the same decision: they wait instead.)
    ckpt = driver._checkpointer()
    busy = driver.single_process and ckpt is not None and ckpt.busy()
    if must or (index % driver.opts.checkpoint_every == 0 and not busy):
        t = time.perf_counter()
        meta = {
            "chunk": c,
            "updates_done": done,
            "fingerprint": driver.fingerprint,
            "metrics_bytes": driver.committed,
            "train_s": driver._chunk_elapsed(driver._chunk_clock),
        }
        if ckpt is None:
            from jaxrl.workflow.checkpoint import Checkpointer

            driver.ckpt = ckpt = Checkpointer(
                driver.rd.checkpoints, driver.opts.keep_checkpoints, asynchronous=True
            )
        ckpt.save(driver._step(c, done), carry, history, meta)
        if must:
            ckpt.wait()
        driver.timing["checkpoint_s"] += time.perf_counter() - t
        driver.checkpoints_written += 1
    if driver.stopping() and done < u:
        raise Stopped


__all__ = [
    "Stopped",
    "after_segment",
    "append",
    "chunk_elapsed",
    "fetch",
    "import_in_background",
    "load_chunk",
    "run_chunk",
    "segments",
    "step",
]
