"""The state of one ``jaxrl train`` launch, shared by its steps: the request, the run
directory, which process this is, the sweep once built and the spec once resolved."""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import TextIO

import jax

from jaxrl.cli.multihost import Watchdog, barrier
from jaxrl.cli.options import RunOptions, TrainRequest
from jaxrl.cli.preflight import Estimate
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.spec import RunSpec
from jaxrl.workflow.sweep import SegmentedSweep

try:  # the clock starts when the process does (imports included), where psutil can tell
    import psutil

    PROCESS_START = psutil.Process().create_time()
except Exception:  # pragma: no cover
    PROCESS_START = time.time()


class Forward:
    """The progress callback baked into programs; forwards to the current reporter (a
    program reused by a later launch reports to that launch's bar)."""

    def __init__(self):
        self.target = None

    def __call__(self, *args):
        if self.target is not None:
            self.target(*args)


@dataclasses.dataclass
class RunState:
    """What the steps of a launch (:mod:`jaxrl.cli.prepare`, :mod:`jaxrl.cli.segments`,
    :mod:`jaxrl.cli.outputs`) read and fill in."""

    req: TrainRequest
    rd: RunDir
    spec: RunSpec  # the request's, then with segment_updates and chunk_size fixed (resolve)
    stream: TextIO  # progress and warnings
    verbose: bool  # print the config, the estimate and the summary (process 0)
    main: bool  # process 0: writes the run directory's files and holds its lock
    single_process: bool
    seg: SegmentedSweep | None = None  # built by prepare.build (or reused)
    forward: Forward | None = None  # the programs' progress callback
    fingerprint: str = ""  # of the resolved spec
    estimate: Estimate | None = None
    watchdog: Watchdog | None = None  # several processes: ends this one when a peer is lost

    @classmethod
    def start(
        cls,
        req: TrainRequest,
        stream: TextIO | None = None,
        verbose: bool = True,
        sweep: SegmentedSweep | None = None,
    ) -> RunState:
        """``sweep``: an earlier launch's :class:`SegmentedSweep` of the same request, whose
        compiled programs this one reuses (benchmarks)."""
        forward = getattr(sweep, "progress", None)
        return cls(
            req=req,
            rd=RunDir(req.run_dir),
            spec=req.spec,
            stream=stream or sys.stderr,
            verbose=verbose,
            main=jax.process_index() == 0,
            single_process=jax.process_count() == 1,
            seg=sweep,
            forward=forward if isinstance(forward, Forward) else None,
        )

    @property
    def opts(self) -> RunOptions:
        return self.req.options

    def say(self, text: str) -> None:
        if self.main and self.verbose:
            print(text, flush=True)

    def pet(self, what: str) -> None:
        """Tell the watchdog (several processes) that the run got to ``what``."""
        if self.watchdog is not None:
            self.watchdog.pet(what)

    def sync(self, name: str) -> None:
        """Barrier across processes (multi-host: the run directory is shared)."""
        if not self.single_process:
            barrier(f"jaxrl:{name}")

    def compile_seconds(self) -> float:
        """Lowering and compiling time of this launch so far."""
        seg = self.seg
        return sum(seg.lower_seconds.values()) + sum(seg.compile_seconds.values())


__all__ = ["PROCESS_START", "Forward", "RunState"]
