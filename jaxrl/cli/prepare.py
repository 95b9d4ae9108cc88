"""Preparing a ``jaxrl train`` run before its first segment: the run directory checks and
lock, the resolved config and the disk estimate, building the sweep and fixing segment length
and chunk size (compiling the main programs), and writing the run directory. Functions of a
:class:`jaxrl.cli.train.Driver`."""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxrl.cli.build import auto_segment_updates, build_sweep, make_trainer_fn


class Forward:
    """The progress callback baked into programs; forwards to the current reporter."""

    def __init__(self):
        self.target = None

    def __call__(self, *args):
        if self.target is not None:
            self.target(*args)


def check_dir(driver) -> None:
    """Refuse what would lose data, before writing anything."""
    from jaxrl.cli.preflight import check_run_dir

    check_run_dir(driver.rd, driver.req.resume, driver.opts.overwrite)


def acquire_lock(driver) -> None:
    """Create the run directory and take its lock (process 0 owns the run directory)."""
    if not driver.main:
        return
    try:
        driver.rd.path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"Cannot create the run directory {driver.rd.path}: {exc}") from None
    driver.lock.acquire()


def report_complete(driver) -> dict[str, Any] | None:
    """The summary of a finished run with this spec (nothing to do), else ``None``."""
    from jaxrl.cli.outputs import already_complete

    summary = already_complete(driver.rd, driver.spec)
    if summary is not None:
        from jaxrl.workflow.summary import format_summary

        driver.say(format_summary(summary["configs"], tuple(driver.spec.grid), "episode_return"))
        driver.say(f"{driver.rd.path} is already complete: nothing to do")
    return summary


def print_config(driver) -> None:
    """Print the resolved config, as ``config.yaml`` holds it."""
    import yaml

    driver.say("# resolved config (" + str(driver.rd.path / "config.yaml") + ")")
    driver.say(yaml.safe_dump(driver.spec.to_dict(), sort_keys=False).rstrip())


def preflight(driver) -> None:
    """Print the size of the run (and a warning when evaluation may outweigh training); refuse
    a disk estimate over the free space (``--force``)."""
    from jaxrl.cli.preflight import check_disk, estimate_run, format_bytes

    est = estimate_run(
        make_trainer_fn(driver.spec), driver.req.config, driver.spec.grid, driver.opts, driver.spec
    )
    need, free = check_disk(est, driver.rd.path, driver.opts.force)
    driver.estimate = est
    driver.say(f"[jaxrl] {est.describe()}; free {format_bytes(free)}")
    if est.warning():
        driver.say(f"[jaxrl] warning: {est.warning()}")
    if need > free:
        driver.say("[jaxrl] warning: the disk estimate exceeds the free space (--force)")


def build(driver) -> None:
    """The segmented sweep (unless the driver reuses one) and its progress forwarder."""
    if driver.seg is None:
        forward = Forward() if driver.opts.progress else None
        driver.seg = build_sweep(driver.spec, driver.req.config, forward)
        driver.forward = forward
    if driver.forward is None:
        driver.forward = Forward()


def resolve(driver) -> None:
    """Fix segment length and chunk size (compiling the main programs) into the spec."""
    from jaxrl.cli.preflight import format_bytes
    from jaxrl.workflow.progress import CompileTicker

    seg, spec, opts = driver.seg, driver.spec, driver.opts
    u = seg.num_updates
    k = None if spec.fused else min(spec.segment_updates or auto_segment_updates(u), u)
    interval = opts.progress_interval
    if interval is None:
        interval = max(1, u // 100) if spec.fused else 0
    seg.progress_interval = interval if opts.progress else 0
    stored_chunk = spec.chunk_size
    ticker = CompileTicker(driver.stream, enabled=driver.main and driver.opts.progress)
    if driver.watchdog is not None:
        driver.watchdog.pause("compiling")
    with ticker:
        chunk = seg.fit_chunk_size(k)
    driver._pet("the other processes after compiling")
    if driver.req.resume and stored_chunk is not None and chunk != stored_chunk:
        raise ValueError(
            f"{driver.rd.path} was run with chunk_size {stored_chunk}, which is not a "
            f"multiple of the {seg.sharding.mesh.devices.size} devices here"
        )
    driver.spec = dataclasses.replace(spec, segment_updates=k, chunk_size=chunk)
    driver.fingerprint = driver.spec.fingerprint()
    memory = seg.memory_need()
    driver.say(
        f"[jaxrl] {seg.plan.num_chunks} chunk(s) of up to {chunk} runs"
        + (f"; device memory per chunk {format_bytes(memory)}" if memory else "")
    )


def write_dir(driver) -> None:
    """A new run's marker, ``config.yaml`` and ``environment.json`` (process 0)."""
    from jaxrl.workflow.runs import environment_info, write_json

    rd = driver.rd
    if driver.req.resume or not driver.main:
        return
    if rd.is_run_dir():
        rd.remove_contents()  # (--overwrite, checked before: only what jaxrl wrote)
    rd.write_marker()
    rd.write_spec(driver.spec)
    write_json(rd.environment, environment_info())


__all__ = [
    "Forward",
    "acquire_lock",
    "build",
    "check_dir",
    "preflight",
    "print_config",
    "report_complete",
    "resolve",
    "write_dir",
]
