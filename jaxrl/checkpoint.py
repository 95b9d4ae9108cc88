"""Checkpoints of a batched training carry with orbax, typed PRNG keys included.

A checkpoint holds three items: ``carry`` (the batch carry of a
:class:`~jaxrl.sweep.SegmentedSweep` chunk, every leaf a sharded ``jax.Array``), ``history``
(host metrics so far, NumPy ``[runs, updates_done]``) and ``meta`` (JSON: chunk, updates done,
the plan's fingerprint). orbax writes each step into a temporary folder and renames it when
complete, so a process killed mid-save leaves the previous steps readable; the manager keeps
the last ``max_to_keep``.

orbax cannot store typed key arrays (``jax.random.key``), so :func:`to_storable` replaces
them by their ``uint32`` key data and :func:`from_storable` wraps them again with the impl
of the restore target.

    ckpt = Checkpointer(run_dir / "checkpoints", max_to_keep=3)
    ckpt.save(step, carry, history, {"chunk": 0, "updates_done": 40, "fingerprint": fp})
    carry, history, meta = ckpt.restore(abstract_carry)  # latest step
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import jax
import numpy as np

for _name in ("absl", "orbax"):
    logging.getLogger(_name).setLevel(logging.WARNING)

import orbax.checkpoint as ocp  # noqa: E402


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, or written by a different run."""


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def to_storable(tree: Any) -> Any:
    """Replace typed key arrays by their ``uint32`` key data (same sharding)."""
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def _key_impl(abstract: Any) -> Any:
    """The PRNG impl of an abstract key array (read inside ``eval_shape``: public API only)."""
    found = []

    def probe(k):
        found.append(jax.random.key_impl(k))
        return jax.random.key_data(k)

    data = jax.eval_shape(probe, abstract)
    return found[0], data


def storable_target(abstract: Any) -> Any:
    """Restore target for :func:`to_storable` output: key leaves become their key data."""

    def leaf(x):
        if not _is_key(x):
            return x
        _, data = _key_impl(jax.ShapeDtypeStruct(x.shape, x.dtype))
        return jax.ShapeDtypeStruct(data.shape, data.dtype, sharding=getattr(x, "sharding", None))

    return jax.tree.map(leaf, abstract)


def from_storable(tree: Any, abstract: Any) -> Any:
    """Invert :func:`to_storable`: wrap key data where ``abstract`` has key arrays."""

    def leaf(x, a):
        if not _is_key(a):
            return x
        impl, _ = _key_impl(jax.ShapeDtypeStruct(a.shape, a.dtype))
        return jax.random.wrap_key_data(x, impl=impl)

    return jax.tree.map(leaf, tree, abstract)


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:300]


def _quiet_manager(directory: Path, max_to_keep: int | None) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(
        max_to_keep=max_to_keep, enable_async_checkpointing=False, create=True
    )
    return ocp.CheckpointManager(directory.absolute(), options=options)


class Checkpointer:
    """Numbered checkpoints of ``(carry, history, meta)`` in ``directory``."""

    def __init__(self, directory: str | os.PathLike, max_to_keep: int | None = 3):
        if max_to_keep is not None and max_to_keep < 1:
            raise ValueError(f"max_to_keep must be >= 1 (or None: keep all), got {max_to_keep}")
        self.directory = Path(directory)
        self._manager = _quiet_manager(self.directory, max_to_keep)

    def steps(self) -> list[int]:
        self._manager.reload()
        return sorted(self._manager.all_steps())

    def latest_step(self) -> int | None:
        steps = self.steps()
        return steps[-1] if steps else None

    def save(self, step: int, carry: Any, history: dict[str, np.ndarray], meta: dict) -> None:
        """Write step ``step`` synchronously (returns once it is complete on disk)."""
        args = ocp.args.Composite(
            carry=ocp.args.StandardSave(to_storable(carry)),
            history=ocp.args.StandardSave({k: np.asarray(v) for k, v in history.items()}),
            meta=ocp.args.JsonSave(meta),
        )
        self._manager.save(step, args=args, force=True)
        self._manager.wait_until_finished()

    def read_meta(self, step: int | None = None) -> dict:
        step = self._step(step)
        try:
            return dict(
                self._manager.restore(
                    step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())
                ).meta
            )
        except Exception as exc:  # orbax raises many kinds for damaged files
            raise CheckpointError(self._damaged(step, exc)) from exc

    def restore(
        self, abstract_carry: Any, step: int | None = None
    ) -> tuple[Any, dict[str, np.ndarray], dict]:
        """``(carry, history, meta)`` of ``step`` (default: latest), carry as ``abstract_carry``
        (shapes, dtypes, shardings; e.g. :meth:`SegmentedSweep.abstract_carry`)."""
        step = self._step(step)
        target = storable_target(abstract_carry)
        args = ocp.args.Composite(
            carry=ocp.args.StandardRestore(target),
            history=ocp.args.StandardRestore(),
            meta=ocp.args.JsonRestore(),
        )
        try:
            out = self._manager.restore(step, args=args)
        except Exception as exc:
            raise CheckpointError(self._damaged(step, exc)) from exc
        got = jax.tree.map(lambda x: (x.shape, x.dtype), out.carry)
        want = jax.tree.map(lambda x: (x.shape, x.dtype), target)
        if got != want:
            raise CheckpointError(
                f"Checkpoint {self.directory / str(step)} holds a carry of a different structure "
                "than this run builds (was it written by another version of the learner?)"
            )
        history = {k: np.asarray(v) for k, v in out.history.items()}
        return from_storable(out.carry, abstract_carry), history, dict(out.meta)

    def _step(self, step: int | None) -> int:
        steps = self.steps()
        if step is None:
            if not steps:
                raise CheckpointError(f"No checkpoint in {self.directory}")
            return steps[-1]
        if step not in steps:
            raise CheckpointError(f"No checkpoint step {step} in {self.directory}; have {steps}")
        return step

    def _damaged(self, step: int, exc: BaseException) -> str:
        return (
            f"Checkpoint {self.directory / str(step)} is damaged or unreadable ({_describe(exc)}). "
            f"Delete that folder to resume from the previous checkpoint, or start afresh."
        )

    def close(self) -> None:
        self._manager.close()


def save_tree(path: str | os.PathLike, tree: Any) -> None:
    """Save a pytree (typed keys allowed) to ``path`` (a new folder), atomically."""
    with ocp.StandardCheckpointer() as ckptr:
        ckptr.save(Path(path).absolute(), to_storable(tree), force=True)
        ckptr.wait_until_finished()


def load_tree(path: str | os.PathLike, abstract: Any | None = None) -> Any:
    """Load a pytree saved by :func:`save_tree`, as ``abstract`` (shapes/dtypes/shardings) if
    given (required to get typed keys back)."""
    path = Path(path).absolute()
    if not path.exists():
        raise CheckpointError(f"No saved tree at {path}")
    try:
        with ocp.StandardCheckpointer() as ckptr:
            if abstract is None:
                return ckptr.restore(path)
            return from_storable(ckptr.restore(path, storable_target(abstract)), abstract)
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(
            f"Saved tree {path} is damaged or unreadable ({_describe(exc)})"
        ) from exc


__all__ = [
    "CheckpointError",
    "Checkpointer",
    "from_storable",
    "load_tree",
    "save_tree",
    "storable_target",
    "to_storable",
]
