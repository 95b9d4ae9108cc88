"""Progress of a running sweep: a tqdm bar fed from inside the jitted program, TensorBoard.

:class:`Progress` is handed to :class:`~jaxrl.workflow.sweep.SegmentedSweep` as its ``progress``
callback: the program calls it (``jax.debug.callback`` under ``lax.cond``) with the number of
updates done in the current chunk, the batch's mean ``env_steps`` per run and its mean
``episode_return``. The driver also calls :meth:`Progress.report` between segments. On a
terminal it draws a tqdm bar (updates done, env steps, steps/s over all runs, ETA, latest
mean return); otherwise it prints a line at most every ``log_every_s`` seconds.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

import numpy as np


def _si(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.3g}{unit}"
    return f"{x:.3g}"


class Progress:
    """Updates done over all chunks, env steps over all runs, steps/s, ETA, mean return.

    Args:
      num_updates: updates per run of each chunk ``[num_chunks]`` (an int: the same for all).
      runs_per_chunk: real (unpadded) runs in each chunk.
      stream: where to draw (default ``sys.stderr``).
      bar: tqdm bar (default: when ``stream`` is a terminal) or plain log lines.
    """

    def __init__(
        self,
        num_updates: int | Sequence[int],
        runs_per_chunk: Sequence[int],
        stream: TextIO | None = None,
        bar: bool | None = None,
        log_every_s: float = 10.0,
    ):
        self.runs_per_chunk = list(runs_per_chunk)
        if isinstance(num_updates, int):
            num_updates = [num_updates] * len(self.runs_per_chunk)
        self.updates_per_chunk = list(num_updates)
        self._offsets = np.concatenate([[0], np.cumsum(self.updates_per_chunk)]).astype(int)
        self.stream = stream or sys.stderr
        self.total = int(self._offsets[-1])
        self.chunk = 0
        self.done = 0  # updates over all chunks (per run)
        self.env_steps = 0.0  # over all runs
        self.episode_return = math.nan
        self.log_every_s = log_every_s
        self._use_bar = self.stream.isatty() if bar is None else bar
        self._bar = None
        self._base_steps = 0.0  # env steps of finished chunks
        self._lock = threading.Lock()
        self._t0: float | None = None  # rates count from the first report (after compiling)
        self._done0 = 0
        self._steps0 = 0.0
        self._last_log = 0.0
        self._logged_final = False

    def start_chunk(self, chunk: int, updates_done: int = 0, env_steps: float = 0.0) -> None:
        """Begin (or resume) ``chunk`` with ``updates_done`` updates (``env_steps`` over its
        runs) already done."""
        with self._lock:
            self.chunk = chunk
            self._base_steps = self.env_steps
            self._set(int(self._offsets[chunk]) + updates_done, self.env_steps + env_steps)

    def finish_chunk(self) -> None:
        with self._lock:
            self._set(int(self._offsets[self.chunk + 1]), self.env_steps)

    def __call__(self, updates_done: Any, env_steps: Any, episode_return: Any) -> None:
        """Called from the program (arrays) or the host (numbers)."""
        self.report(int(np.asarray(updates_done)), float(np.asarray(env_steps)),
                    float(np.asarray(episode_return)))  # fmt: skip

    def report(self, updates_done: int, mean_env_steps: float, episode_return: float) -> None:
        """``updates_done`` in the current chunk; ``mean_env_steps`` per run of the chunk."""
        with self._lock:
            done = int(self._offsets[self.chunk]) + updates_done
            if done < self.done:  # a late callback from an earlier point: ignore
                return
            if self._t0 is None:
                self._t0, self._done0, self._steps0 = time.perf_counter(), self.done, self.env_steps
                if self._use_bar:
                    from tqdm.auto import tqdm

                    self._bar = tqdm(total=self.total, initial=self.done, unit="upd",
                                     file=self.stream, dynamic_ncols=True)  # fmt: skip
            if not math.isnan(episode_return):
                self.episode_return = episode_return
            runs = self.runs_per_chunk[self.chunk]
            self._set(done, self._base_steps + mean_env_steps * runs)

    def steps_per_second(self) -> float:
        dt = time.perf_counter() - self._t0 if self._t0 is not None else 0.0
        return (self.env_steps - self._steps0) / dt if dt > 0 else math.nan

    def _set(self, done: int, env_steps: float) -> None:
        self.done, self.env_steps = done, env_steps
        sps = self.steps_per_second()
        fields = {"steps": _si(env_steps), "steps/s": _si(sps) if sps == sps else "-",
                  "return": f"{self.episode_return:.4g}"}  # fmt: skip
        if self._bar is not None:
            self._bar.n = done
            self._bar.set_postfix(fields, refresh=False)
            self._bar.refresh()
            return
        if self._use_bar or self._t0 is None:
            return
        now = time.perf_counter()
        final = done >= self.total
        if (final and self._logged_final) or (
            not final and now - self._last_log < self.log_every_s
        ):
            return
        self._logged_final, self._last_log = final, now
        eta = ""
        if done > self._done0 and done < self.total:
            rate = (done - self._done0) / max(now - self._t0, 1e-9)
            eta = f" eta {time.strftime('%H:%M:%S', time.gmtime((self.total - done) / rate))}"
        text = " ".join(f"{k} {v}" for k, v in fields.items())
        print(f"[jaxrl] {done}/{self.total} updates {text}{eta}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class CompileTicker:
    """``with CompileTicker(stream, "compiling"):`` prints ``compiling... 12s`` on ``stream``
    every ``every_s`` seconds (in place on a terminal) until the block ends, then the total."""

    def __init__(self, stream: TextIO | None = None, label: str = "compiling",
                 every_s: float = 5.0, enabled: bool = True):  # fmt: skip
        self.stream = stream or sys.stderr
        self.label, self.every_s, self.enabled = label, every_s, enabled
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tty = self.stream.isatty()
        self.seconds = 0.0

    def _tick(self, t0: float) -> None:
        interval = 1.0 if self._tty else self.every_s
        while not self._stop.wait(interval):
            text = f"[jaxrl] {self.label}... {time.perf_counter() - t0:.0f}s"
            print(f"\r{text}" if self._tty else text, end="" if self._tty else "\n",
                  file=self.stream, flush=True)  # fmt: skip

    def __enter__(self) -> CompileTicker:
        self._t0 = time.perf_counter()
        if self.enabled:
            print(f"[jaxrl] {self.label}...", file=self.stream, flush=True)
            self._thread = threading.Thread(target=self._tick, args=(self._t0,), daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.seconds = time.perf_counter() - self._t0
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            end = "\n" if self._tty else ""
            print(f"{end}[jaxrl] {self.label}: done in {self.seconds:.1f}s", file=self.stream,
                  flush=True)  # fmt: skip


class TensorBoardLogger:
    """Per-configuration means of every metric, written with tensorboardX.

    Tags are ``<metric>/<config label>``; the step is the configuration's mean ``env_steps``.
    """

    def __init__(self, logdir: str, labels: Sequence[str]):
        try:
            from tensorboardX import SummaryWriter
        except ImportError:
            raise ValueError(
                "--tensorboard needs tensorboardX: pip install 'jaxrl[tensorboard]'"
            ) from None
        self.writer = SummaryWriter(logdir)
        self.labels = list(labels)

    def log(self, metrics: Mapping[str, np.ndarray], config_ids: np.ndarray, start: int) -> None:
        """``metrics``: ``{name: [runs, K]}`` of updates ``start + 1 ..``; ``config_ids``: ``[runs]``."""
        steps = metrics.get("env_steps")
        for c in np.unique(config_ids):
            rows = config_ids == c
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                means = {
                    k: np.nanmean(np.asarray(v, np.float64)[rows], 0) for k, v in metrics.items()
                }
            for name, values in means.items():
                for k, v in enumerate(values):
                    if not math.isnan(v):
                        step = int(means["env_steps"][k]) if steps is not None else start + k + 1
                        self.writer.add_scalar(f"{name}/{self.labels[c]}", v, step)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


__all__ = ["CompileTicker", "Progress", "TensorBoardLogger"]
