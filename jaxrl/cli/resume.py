"""Resuming a run: which checkpoint of the chunk in progress to restore, and what to do when
checkpoints are damaged (fall back to the previous one, with a warning) or missing (an error:
the run's progress is lost). Functions of a :class:`jaxrl.cli.train.Driver`."""

from __future__ import annotations


def check_fingerprint(driver) -> None:
    """A resumed run's checkpoints and chunk files must come from this configuration."""
    from jaxrl.workflow.checkpoint import CheckpointError

    fp = driver.spec.fingerprint()
    ckpt = checkpointer(driver)
    if ckpt is None:
        return
    for step in reversed(ckpt.steps()):
        try:
            meta = ckpt.read_meta(step)
        except CheckpointError:
            continue  # damaged: the chunk's restore falls back past it
        if meta.get("fingerprint") != fp:
            raise CheckpointError(
                f"Checkpoint {driver.rd.checkpoints / str(step)} was written by a different "
                f"run configuration (fingerprint {meta.get('fingerprint')}, this run {fp}); "
                "start a new run directory"
            )
        return


def checkpointer(driver):
    """The run's checkpoint manager, created with the folder at the first save (so an
    existing but empty ``checkpoints/`` means checkpoints were lost)."""
    from jaxrl.workflow.checkpoint import Checkpointer

    if driver.spec.fused:
        return None
    if driver.ckpt is None and driver.rd.checkpoints.is_dir():
        driver.ckpt = Checkpointer(
            driver.rd.checkpoints, driver.opts.keep_checkpoints, asynchronous=True
        )
    return driver.ckpt


def restore_chunk(driver, c: int, inputs):
    """``(carry, history, meta)`` of the latest readable checkpoint of chunk ``c``, or
    ``None`` to start the chunk afresh; a damaged checkpoint falls back to the one before
    (with a warning, the damaged one is moved aside)."""
    from jaxrl.workflow.checkpoint import CheckpointError

    ckpt = checkpointer(driver)
    if ckpt is None:
        return None
    steps = ckpt.steps()
    if not steps:
        if any("tmp" in p.name for p in driver.rd.checkpoints.iterdir()):
            return None  # the first save was interrupted: nothing was lost
        raise CheckpointError(
            f"{driver.rd.checkpoints} is empty, but this run wrote checkpoints there: its "
            f"progress is lost. Start again with --overwrite (or delete "
            f"{driver.rd.checkpoints} to restart chunk {c} from update 0)"
        )
    for step in reversed(steps):
        try:
            meta = ckpt.read_meta(step)
            if meta.get("chunk") != c:
                return None  # the latest is of a finished chunk: start this one
            carry, history, meta = ckpt.restore(driver.seg.abstract_carry(inputs), step)
            return carry, history, meta
        except CheckpointError as exc:
            earlier = [s for s in steps if s < step]
            print(
                f"jaxrl: warning: {exc} Falling back to "
                + (f"checkpoint {earlier[-1]}." if earlier else "the start of the chunk."),
                file=driver.stream,
            )
            if driver.main:  # (one process renames; the others see it after the barrier)
                ckpt.set_aside(step)
            driver._sync(f"set aside checkpoint {step}")
    if driver.rd.finished_chunks() or c == 0:
        return None
    raise CheckpointError(f"No readable checkpoint of chunk {c} in {driver.rd.checkpoints}")


__all__ = ["check_fingerprint", "checkpointer", "restore_chunk"]
