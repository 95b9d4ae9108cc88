"""Progress of a running sweep: a tqdm bar fed from inside the jitted program, TensorBoard.

:class:`Progress` is handed to :class:`~jaxrl.workflow.sweep.SegmentedSweep` as its ``progress``
callback: the program calls it (``jax.debug.callback`` under ``lax.cond``) with the number of
updates done in the current chunk, the batch's mean ``env_steps`` per run and its mean
``episode_return``. The driver also calls :meth:`Progress.report` between segments. On a
terminal it draws a tqdm bar (updates done, env steps, steps/s over all runs, ETA, latest
mean return); otherwise it prints a line at most every ``log_every_s`` seconds.

Rates and the ETA count only the work done while the clock runs: the driver starts it
(:meth:`Progress.start_clock`) when it dispatches a chunk's first update, so the first
report's rate covers the first segment's whole time, and the clock stops at the chunk's end.
Steps of chunks or checkpoints restored from disk, and compile time spent while it runs
(``paused``), are left out, as in the run's measured ``env_steps_per_s``.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, TextIO

import numpy as np


def _si(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.3g}{unit}"
    return f"{x:.3g}"


# tqdm without its own rate and ETA, which would count restored updates as done just now
# and compile time as work: the postfix has ours.
_BAR_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"


class _Clock(NamedTuple):
    """A running interval of :class:`Progress`'s clock: where it started."""

    t0: float  # perf_counter
    paused0: float  # paused() then
    paused: Callable[[], float] | None
    steps0: float  # env steps (over all runs) then
    done0: int  # updates (per run) then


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
        self._clock: _Clock | None = None  # the running interval (start_clock .. finish_chunk)
        self._timed = (0.0, 0.0, 0)  # seconds, env steps and updates of finished intervals
        self._last_log = 0.0
        self._logged_final = False

    def start_chunk(self, chunk: int, updates_done: int = 0, env_steps: float = 0.0) -> None:
        """Begin (or resume) ``chunk`` with ``updates_done`` updates (``env_steps`` over its
        runs) already done."""
        with self._lock:
            self.chunk = chunk
            self._base_steps = self.env_steps
            self._set(int(self._offsets[chunk]) + updates_done, self.env_steps + env_steps)

    def start_clock(self, paused: Callable[[], float] | None = None) -> None:
        """Start timing the work from now (call when the chunk's first update is dispatched,
        after :meth:`start_chunk`); ``paused()``: seconds not to count (compile time, growing
        while the clock runs). :meth:`finish_chunk` stops it."""
        with self._lock:
            now, off = time.perf_counter(), paused() if paused else 0.0
            self._clock = _Clock(now, off, paused, self.env_steps, self.done)
            if self._use_bar and self._bar is None:
                from tqdm.auto import tqdm

                self._bar = tqdm(
                    total=self.total,
                    initial=self.done,
                    unit="upd",
                    file=self.stream,
                    dynamic_ncols=True,
                    bar_format=_BAR_FORMAT,
                )

    def finish_chunk(self) -> None:
        with self._lock:
            self._set(int(self._offsets[self.chunk + 1]), self.env_steps, closing=True)
            if self._clock is not None:
                self._timed = self._elapsed()
                self._clock = None

    def __call__(self, updates_done: Any, env_steps: Any, episode_return: Any) -> None:
        """Called from the program (arrays) or the host (numbers)."""
        self.report(
            int(np.asarray(updates_done)),
            float(np.asarray(env_steps)),
            float(np.asarray(episode_return)),
        )

    def report(self, updates_done: int, mean_env_steps: float, episode_return: float) -> None:
        """``updates_done`` in the current chunk; ``mean_env_steps`` per run of the chunk."""
        with self._lock:
            done = int(self._offsets[self.chunk]) + updates_done
            if done < self.done:  # a late callback from an earlier point: ignore
                return
            if not math.isnan(episode_return):
                self.episode_return = episode_return
            runs = self.runs_per_chunk[self.chunk]
            self._set(done, self._base_steps + mean_env_steps * runs)

    def _elapsed(self) -> tuple[float, float, int]:
        """Seconds, env steps and updates (per run) timed so far, the running interval's
        included."""
        seconds, steps, updates = self._timed
        k = self._clock
        if k is None:
            return self._timed
        off = (k.paused() if k.paused else 0.0) - k.paused0
        seconds += max(time.perf_counter() - k.t0 - off, 0.0)
        return seconds, steps + self.env_steps - k.steps0, updates + self.done - k.done0

    def steps_per_second(self) -> float:
        """Env steps per second over all runs, of the timed work (NaN before any)."""
        seconds, steps, _ = self._elapsed()
        return steps / seconds if seconds > 0 and steps > 0 else math.nan

    def eta_seconds(self) -> float:
        """Seconds left at the timed rate of updates (NaN before any update was timed)."""
        seconds, _, updates = self._elapsed()
        if updates <= 0 or seconds <= 0:
            return math.nan
        return (self.total - self.done) * seconds / updates

    def _set(self, done: int, env_steps: float, closing: bool = False) -> None:
        """Record and show ``done`` updates; the log's last line is printed when the last
        chunk closes (``closing``), so that its rate covers that chunk's checkpoints too."""
        self.done, self.env_steps = done, env_steps
        sps, eta = self.steps_per_second(), self.eta_seconds()
        fields = {
            "steps": _si(env_steps),
            "steps/s": _si(sps) if sps == sps else "-",
            "return": f"{self.episode_return:.4g}",
        }
        if eta == eta and done < self.total:
            fields["eta"] = time.strftime("%H:%M:%S", time.gmtime(eta))
        if self._bar is not None:
            self._bar.n = done
            self._bar.set_postfix(fields, refresh=False)
            self._bar.refresh()
            return
        if self._use_bar or self._clock is None:
            return
        now = time.perf_counter()
        final = done >= self.total
        if (final and (self._logged_final or not closing)) or (
            not final and now - self._last_log < self.log_every_s
        ):
            return
        self._logged_final, self._last_log = final, now
        text = " ".join(f"{k} {v}" for k, v in fields.items())
        print(f"[jaxrl] {done}/{self.total} updates {text}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class CompileTicker:
    """``with CompileTicker(stream, "compiling"):`` prints ``compiling... 12s`` on ``stream``
    every ``every_s`` seconds (in place on a terminal) until the block ends, then the total."""

    def __init__(
        self,
        stream: TextIO | None = None,
        label: str = "compiling",
        every_s: float = 5.0,
        enabled: bool = True,
    ):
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
            print(
                f"\r{text}" if self._tty else text,
                end="" if self._tty else "\n",
                file=self.stream,
                flush=True,
            )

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
            print(
                f"{end}[jaxrl] {self.label}: done in {self.seconds:.1f}s",
                file=self.stream,
                flush=True,
            )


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
