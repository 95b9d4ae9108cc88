"""The training driver behind ``jaxrl train``: segments, checkpoints, resume, outputs.

Before anything compiles the driver checks the run directory (marker, lock, writability),
prints the resolved config and the size of the run, and refuses a run whose disk estimate
exceeds the free space (unless ``--force``); then it trains chunk by chunk, segment by segment
(:class:`~jaxrl.cli.segments.SegmentLoop`), and writes the finished run's table, summary and
plots. A resumed run skips finished chunks and restores the chunk in progress from its latest
readable checkpoint, then runs the same compiled programs on the same inputs: on the same
device and software it ends with the same bits as an uninterrupted run.

The pieces: :class:`~jaxrl.cli.run_state.RunState` (what a launch knows),
:mod:`jaxrl.cli.prepare` (the steps before the first segment), :mod:`jaxrl.cli.segments` (the
segment loop and the files it writes), :mod:`jaxrl.cli.resume` (checkpoints to restore),
:mod:`jaxrl.cli.outputs` (the finished run). :class:`Driver` wires them.
"""

from __future__ import annotations

import time
from typing import Any, TextIO

from jaxrl.cli import prepare, resume
from jaxrl.cli.lock import RunLock
from jaxrl.cli.multihost import Watchdog
from jaxrl.cli.options import TrainRequest
from jaxrl.cli.outputs import finish
from jaxrl.cli.run_state import RunState
from jaxrl.cli.segments import SegmentLoop, Stopped
from jaxrl.workflow.sweep import SegmentedSweep


class Driver:
    """Runs a :class:`TrainRequest` (see the module docstring)."""

    def __init__(
        self,
        req: TrainRequest,
        stream: TextIO | None = None,
        verbose: bool = True,
        sweep: SegmentedSweep | None = None,
    ):
        """``sweep``: a :class:`SegmentedSweep` of an earlier driver of the same request, to
        reuse its compiled programs (benchmarks)."""
        self.state = RunState.start(req, stream, verbose, sweep)
        self.lock = RunLock(self.state.rd.lock)

    @property
    def seg(self) -> SegmentedSweep | None:
        """The run's sweep (built by :meth:`run`), whose programs a later driver may reuse."""
        return self.state.seg

    def run(self) -> dict[str, Any]:
        """Train the request into its run directory; returns the summary (``summary.json``),
        or ``{"complete": False, ...}`` when ``--stop-after`` stopped it."""
        t_begin = time.perf_counter()
        state = self.state
        if state.req.resume:  # (read only: a finished run is left exactly as it is)
            done = prepare.report_complete(state)
            if done is not None:
                return done
        prepare.check_dir(state)
        prepare.acquire_lock(state, self.lock)
        if not state.single_process:
            state.watchdog = Watchdog(state.opts.multihost_timeout, state.stream).start()
        try:
            return self._run_locked(t_begin)
        finally:
            self.lock.release()
            if state.watchdog is not None:
                state.watchdog.stop()

    def _run_locked(self, t_begin: float) -> dict[str, Any]:
        state = self.state
        prepare.print_config(state)
        prepare.preflight(state)
        prepare.build(state)
        ckpt = None
        if state.req.resume:  # check the checkpoints before compiling anything
            ckpt = resume.open_checkpointer(state)
            resume.check_fingerprint(state, ckpt)
        prepare.resolve(state)
        prepare.write_dir(state)
        state.sync("run directory ready")
        loop = SegmentLoop(state, ckpt)
        try:
            results = loop.run()
        except Stopped:
            unit = "chunk" if state.spec.fused else "segment"
            state.say(
                f"Stopped after {state.opts.stop_after} {unit}(s) (--stop-after); continue "
                f"with: jaxrl train --resume {state.rd.path}"
            )
            return {"complete": False, "run_dir": str(state.rd.path)}
        return finish(state, loop, results, time.perf_counter() - t_begin)


def train(req: TrainRequest, stream: TextIO | None = None) -> dict[str, Any]:
    """Run ``jaxrl train``'s request; returns the summary."""
    return Driver(req, stream).run()


__all__ = ["Driver", "train"]
