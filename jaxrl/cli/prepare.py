"""Preparing a ``jaxrl train`` launch before its first segment: the run directory checks and
lock, the resolved config and the disk estimate, building the sweep and fixing segment length
and chunk size (compiling the main programs), and writing the run directory. Each step reads
and fills in the launch's :class:`~jaxrl.cli.run_state.RunState`."""

from __future__ import annotations

import dataclasses
from typing import Any

import yaml

from jaxrl.cli.lock import RunLock
from jaxrl.cli.outputs import already_complete
from jaxrl.cli.preflight import check_disk, check_run_dir, estimate_run, format_bytes
from jaxrl.cli.run_state import Forward, RunState
from jaxrl.workflow.atomic_io import write_json
from jaxrl.workflow.build import auto_segment_updates, build_sweep, trainer_maker
from jaxrl.workflow.progress import CompileTicker
from jaxrl.workflow.runs import environment_info
from jaxrl.workflow.summary import format_summary


def report_complete(state: RunState) -> dict[str, Any] | None:
    """The summary of a finished run with this spec (nothing to do), else ``None``."""
    summary = already_complete(state.rd, state.spec)
    if summary is not None:
        state.say(format_summary(summary["configs"], tuple(state.spec.grid), "episode_return"))
        state.say(f"{state.rd.path} is already complete: nothing to do")
    return summary


def check_dir(state: RunState) -> None:
    """Refuse what would lose data, before writing anything."""
    check_run_dir(state.rd, state.req.resume, state.opts.overwrite)


def acquire_lock(state: RunState, lock: RunLock) -> None:
    """Create the run directory and take its lock (process 0 owns the run directory)."""
    if not state.main:
        return
    try:
        state.rd.path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"Cannot create the run directory {state.rd.path}: {exc}") from None
    lock.acquire()


def print_config(state: RunState) -> None:
    """Print the resolved config, as ``config.yaml`` holds it."""
    state.say("# resolved config (" + str(state.rd.config) + ")")
    state.say(yaml.safe_dump(state.spec.to_dict(), sort_keys=False).rstrip())


def preflight(state: RunState) -> None:
    """Print the size of the run (and a warning when evaluation may outweigh training); refuse
    a disk estimate over the free space (``--force``)."""
    spec, opts = state.spec, state.opts
    est = estimate_run(trainer_maker(spec), state.req.config, spec.grid, opts, spec)
    need, free = check_disk(est, state.rd.path, opts.force)
    state.estimate = est
    state.say(f"[jaxrl] {est.describe()}; free {format_bytes(free)}")
    if est.warning():
        state.say(f"[jaxrl] warning: {est.warning()}")
    if need > free:
        state.say("[jaxrl] warning: the disk estimate exceeds the free space (--force)")


def build(state: RunState) -> None:
    """The segmented sweep (unless the launch reuses one) and its progress forwarder."""
    if state.seg is None:
        forward = Forward() if state.opts.progress else None
        state.seg = build_sweep(state.spec, state.req.config, forward)
        state.forward = forward
    if state.forward is None:
        state.forward = Forward()


def resolve(state: RunState) -> None:
    """Fix segment length and chunk size (compiling the main programs) into the spec."""
    seg, spec, opts = state.seg, state.spec, state.opts
    u = seg.num_updates
    k = None if spec.fused else min(spec.segment_updates or auto_segment_updates(u), u)
    interval = opts.progress_interval
    if interval is None:
        interval = max(1, u // 100) if spec.fused else 0
    seg.progress_interval = interval if opts.progress else 0
    stored_chunk = spec.chunk_size
    ticker = CompileTicker(state.stream, enabled=state.main and opts.progress)
    if state.watchdog is not None:
        state.watchdog.pause("compiling")
    with ticker:
        chunk = seg.fit_chunk_size(k)
    state.pet("the other processes after compiling")
    if state.req.resume and stored_chunk is not None and chunk != stored_chunk:
        raise ValueError(
            f"{state.rd.path} was run with chunk_size {stored_chunk}, which is not a "
            f"multiple of the {seg.sharding.mesh.devices.size} devices here"
        )
    state.spec = dataclasses.replace(spec, segment_updates=k, chunk_size=chunk)
    state.fingerprint = state.spec.fingerprint()
    memory = seg.memory_need()
    state.say(
        f"[jaxrl] {seg.plan.num_chunks} chunk(s) of up to {chunk} runs"
        + (f"; device memory per chunk {format_bytes(memory)}" if memory else "")
    )


def write_dir(state: RunState) -> None:
    """A new run's marker, ``config.yaml`` and ``environment.json`` (process 0)."""
    rd = state.rd
    if state.req.resume or not state.main:
        return
    if rd.is_run_dir():
        rd.remove_contents()  # (--overwrite, checked before: only what jaxrl wrote)
    rd.write_marker()
    rd.write_spec(state.spec)
    write_json(rd.environment, environment_info())


__all__ = [
    "acquire_lock",
    "build",
    "check_dir",
    "preflight",
    "print_config",
    "report_complete",
    "resolve",
    "write_dir",
]
