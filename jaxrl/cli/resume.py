"""Resuming a run: which checkpoint of the chunk in progress to restore, and what to do when
checkpoints are damaged (fall back to the previous one, with a warning) or missing (an error:
the run's progress is lost)."""

from __future__ import annotations

from typing import Any

from jaxrl.cli.run_state import RunState
from jaxrl.workflow.checkpoint import Checkpointer, CheckpointError


def open_checkpointer(state: RunState) -> Checkpointer | None:
    """The run's checkpoint manager when ``checkpoints/`` exists (it is created with the
    first save, so an existing but empty folder means checkpoints were lost); ``None`` for a
    fused run or before the first save."""
    if state.spec.fused or not state.rd.checkpoints.is_dir():
        return None
    return Checkpointer(state.rd.checkpoints, state.opts.keep_checkpoints, asynchronous=True)


def check_fingerprint(state: RunState, ckpt: Checkpointer | None) -> None:
    """A resumed run's latest readable checkpoint must come from this configuration."""
    if ckpt is None:
        return
    fp = state.spec.fingerprint()
    for step in reversed(ckpt.steps()):
        try:
            meta = ckpt.read_meta(step)
        except CheckpointError:
            continue  # damaged: the chunk's restore falls back past it
        if meta.get("fingerprint") != fp:
            raise CheckpointError(
                f"Checkpoint {state.rd.checkpoints / str(step)} was written by a different "
                f"run configuration (fingerprint {meta.get('fingerprint')}, this run {fp}); "
                "start a new run directory"
            )
        return


def restore_chunk(
    state: RunState, ckpt: Checkpointer | None, c: int, inputs: Any
) -> tuple[Any, dict, dict] | None:
    """``(carry, history, meta)`` of the latest readable checkpoint of chunk ``c``, or
    ``None`` to start the chunk afresh; a damaged checkpoint falls back to the one before
    (with a warning, the damaged one is moved aside)."""
    if ckpt is None:
        return None
    rd = state.rd
    steps = ckpt.steps()
    if not steps:
        if any("tmp" in p.name for p in rd.checkpoints.iterdir()):
            return None  # the first save was interrupted: nothing was lost
        raise CheckpointError(
            f"{rd.checkpoints} is empty, but this run wrote checkpoints there: its progress "
            f"is lost. Start again with --overwrite (or delete {rd.checkpoints} to restart "
            f"chunk {c} from update 0)"
        )
    for step in reversed(steps):
        try:
            meta = ckpt.read_meta(step)
            if meta.get("chunk") != c:
                return None  # the latest is of a finished chunk: start this one
            return ckpt.restore(state.seg.abstract_carry(inputs), step)
        except CheckpointError as exc:
            earlier = [s for s in steps if s < step]
            print(
                f"jaxrl: warning: {exc} Falling back to "
                + (f"checkpoint {earlier[-1]}." if earlier else "the start of the chunk."),
                file=state.stream,
            )
            if state.main:  # (one process renames; the others see it after the barrier)
                ckpt.set_aside(step)
            state.sync(f"set aside checkpoint {step}")
    if rd.finished_chunks() or c == 0:
        return None
    raise CheckpointError(f"No readable checkpoint of chunk {c} in {rd.checkpoints}")


__all__ = ["check_fingerprint", "open_checkpointer", "restore_chunk"]
