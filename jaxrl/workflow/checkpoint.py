"""Checkpoints of a batched training carry with orbax, typed PRNG keys included.

A checkpoint holds three items: ``carry`` (the batch carry of a
:class:`~jaxrl.workflow.sweep.SegmentedSweep` chunk, every leaf a sharded ``jax.Array``), ``history``
(host metrics so far, NumPy ``[runs, updates_done]``) and ``meta`` (JSON: chunk, updates done,
the plan's fingerprint). orbax writes each step into a temporary folder and renames it when
complete, so a process killed mid-save leaves the previous steps readable; the manager keeps
the last ``max_to_keep``.

orbax cannot store typed key arrays (``jax.random.key``) nor arrays of zero size (MJX's
``Data.act`` is ``[..., 0]`` for a model without actuator states), so :func:`to_storable`
replaces a key array by its ``uint32`` key data and an array of zero size by a small record of
its shape and dtype; :func:`from_storable` turns both back into what the restore target has
(the impl of its keys; an empty array of its shape, dtype and sharding).

    ckpt = Checkpointer(run_dir / "checkpoints", max_to_keep=3)
    ckpt.save(step, carry, history, {"chunk": 0, "updates_done": 40, "fingerprint": fp})
    carry, history, meta = ckpt.restore(abstract_carry)  # latest step
"""

from __future__ import annotations

import logging
import math
import os
import threading
from pathlib import Path
from typing import Any

import jax
import numpy as np

for _name in ("absl", "orbax"):  # orbax logs every save at INFO
    logging.getLogger(_name).setLevel(logging.WARNING)


def _ocp():
    """``orbax.checkpoint``, imported on first use: the key helpers below do not need it, and
    its import (about 0.3 s) is kept out of the time to a run's start."""
    import orbax.checkpoint as ocp

    return ocp


_FORMAT = "_jaxrl_history_format"


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, or written by a different run."""


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


# An array of zero size is stored as {_EMPTY_SHAPE: its shape, _EMPTY_DTYPE: a scalar of its
# dtype}: two small arrays orbax can store, readable without a restore target too.
_EMPTY_SHAPE = "_jaxrl_empty_shape"
_EMPTY_DTYPE = "_jaxrl_empty_dtype"


def _is_empty(x: Any) -> bool:
    return hasattr(x, "shape") and hasattr(x, "dtype") and math.prod(x.shape) == 0


def _is_empty_record(x: Any) -> bool:
    return isinstance(x, dict) and set(x) == {_EMPTY_SHAPE, _EMPTY_DTYPE}


def _empty_record(shape: tuple[int, ...], dtype: Any) -> dict[str, np.ndarray]:
    return {_EMPTY_SHAPE: np.asarray(shape, np.int64), _EMPTY_DTYPE: np.zeros((), dtype)}


def to_storable(tree: Any) -> Any:
    """Replace typed key arrays by their ``uint32`` key data (same sharding), and arrays of
    zero size by a record of their shape and dtype."""

    def leaf(x):
        if _is_key(x):
            x = jax.random.key_data(x)
        return _empty_record(x.shape, x.dtype) if _is_empty(x) else x

    return jax.tree.map(leaf, tree)


def _key_impl(abstract: Any) -> Any:
    """The PRNG impl of an abstract key array (read inside ``eval_shape``: public API only)."""
    found = []

    def probe(k):
        found.append(jax.random.key_impl(k))
        return jax.random.key_data(k)

    data = jax.eval_shape(probe, abstract)
    return found[0], data


def storable_target(abstract: Any) -> Any:
    """Restore target for :func:`to_storable` output: key leaves become their key data, and
    leaves of zero size the record :func:`to_storable` writes for them."""

    def leaf(x):
        sharding = getattr(x, "sharding", None)
        if _is_key(x):
            _, x = _key_impl(jax.ShapeDtypeStruct(x.shape, x.dtype))
        if _is_empty(x):
            return _empty_record(x.shape, x.dtype)
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)

    return jax.tree.map(leaf, abstract)


def _empty(shape: tuple[int, ...], dtype: Any, sharding: Any) -> jax.Array:
    """An array of zero size, on ``sharding`` if it is a ``jax.sharding.Sharding``."""
    if isinstance(sharding, jax.sharding.Sharding):
        host = np.zeros(shape, dtype)
        return jax.make_array_from_callback(shape, sharding, lambda index: host[index])
    return jax.numpy.zeros(shape, dtype)


def from_storable(tree: Any, abstract: Any) -> Any:
    """Invert :func:`to_storable`: wrap key data where ``abstract`` has key arrays, and make
    arrays of zero size where it has them."""

    def leaf(a, x):
        key = _is_key(a)
        impl, data = _key_impl(jax.ShapeDtypeStruct(a.shape, a.dtype)) if key else (None, a)
        if _is_empty(a):
            x = _empty(data.shape, data.dtype, getattr(a, "sharding", None))
        return jax.random.wrap_key_data(x, impl=impl) if key else x

    return jax.tree.map(leaf, abstract, tree)


def _plain_empty(tree: Any) -> Any:
    """Records of arrays of zero size (read without a target) back to empty NumPy arrays."""
    return jax.tree.map(
        lambda x: (
            np.zeros(tuple(x[_EMPTY_SHAPE]), x[_EMPTY_DTYPE].dtype) if _is_empty_record(x) else x
        ),
        tree,
        is_leaf=_is_empty_record,
    )


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:300]


class Checkpointer:
    """Numbered checkpoints of ``(carry, history, meta)`` in ``directory``.

    With ``asynchronous=True``, :meth:`save` returns at once: in a single process the whole
    save (orbax's blocking part too: copying the arrays to the host, creating the step's
    temporary folder) runs on a worker thread, and orbax writes the files on its own
    background thread (with several processes orbax's blocking part runs in the caller, as
    its collectives need). The next save, :meth:`wait`, :meth:`close` and every read wait for
    the one in flight (and raise its error, if any); a process killed meanwhile loses only
    that checkpoint. The saved ``carry`` must not be donated or changed in place until then
    (jax arrays are immutable); ``history`` is copied when :meth:`save` is called.
    """

    def __init__(
        self, directory: str | os.PathLike, max_to_keep: int | None = 3, asynchronous: bool = False
    ):
        ocp = _ocp()
        if max_to_keep is not None and max_to_keep < 1:
            raise ValueError(f"max_to_keep must be >= 1 (or None: keep all), got {max_to_keep}")
        self.directory = Path(directory)
        self.asynchronous = asynchronous
        options = ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep, enable_async_checkpointing=asynchronous, create=True
        )
        self._manager = ocp.CheckpointManager(self.directory.absolute(), options=options)
        self._threaded = asynchronous and jax.process_count() == 1
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def steps(self) -> list[int]:
        self._join()
        self._manager.reload()
        return sorted(self._manager.all_steps())

    def latest_step(self) -> int | None:
        steps = self.steps()
        return steps[-1] if steps else None

    def save(self, step: int, carry: Any, history: dict[str, np.ndarray], meta: dict) -> None:
        """Write step ``step`` (synchronous: returns once it is complete on disk; asynchronous:
        see the class docstring)."""
        ocp = _ocp()
        self._join()
        args = ocp.args.Composite(
            carry=ocp.args.StandardSave(to_storable(carry)),
            # (orbax refuses empty trees: a format tag keeps even an empty history storable)
            history=ocp.args.StandardSave(
                {_FORMAT: np.int32(1), **{k: np.asarray(v) for k, v in history.items()}}
            ),
            meta=ocp.args.JsonSave(dict(meta)),
        )
        if self._threaded:
            self._thread = threading.Thread(
                target=self._save_in_thread, args=(step, args), name="jaxrl-checkpoint"
            )
            self._thread.start()
            return
        self._manager.save(step, args=args, force=True)
        if not self.asynchronous:
            self._manager.wait_until_finished()

    def _save_in_thread(self, step: int, args: Any) -> None:
        try:
            self._manager.save(step, args=args, force=True)
        except BaseException as exc:  # raised in the caller by the next _join
            self._error = exc

    def _join(self) -> None:
        """Wait for the worker thread of a save in flight; raise its error."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    def busy(self) -> bool:
        """Whether an asynchronous save is still being written."""
        alive = self._thread is not None and self._thread.is_alive()
        return alive or self._manager.is_saving_in_progress()

    def wait(self) -> None:
        """Block until an asynchronous save is complete on disk."""
        self._join()
        self._manager.wait_until_finished()

    def read_meta(self, step: int | None = None) -> dict:
        ocp = _ocp()
        step = self._step(step)  # (waits for a save in flight)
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
        ocp = _ocp()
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
        history = {k: np.asarray(v) for k, v in out.history.items() if k != _FORMAT}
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
            f"Checkpoint {self.directory / str(step)} is damaged or unreadable ({_describe(exc)})."
        )

    def set_aside(self, step: int) -> Path:
        """Rename a (damaged) step's folder to ``damaged-STEP-TIME`` so that it is no longer a
        step (and a new save of that step can take its place); returns the new path."""
        import time

        self._join()
        src = self.directory / str(step)
        dst = self.directory / f"damaged-{step}-{time.strftime('%Y%m%d-%H%M%S')}"
        src.rename(dst)
        self._manager.reload()
        return dst

    def close(self) -> None:
        try:
            self.wait()
        finally:
            self._manager.close()


def save_tree(path: str | os.PathLike, tree: Any) -> None:
    """Save a pytree (typed keys allowed) to ``path`` (a new folder), atomically."""
    ocp = _ocp()
    with ocp.StandardCheckpointer() as ckptr:
        ckptr.save(Path(path).absolute(), to_storable(tree), force=True)
        ckptr.wait_until_finished()


def load_tree(path: str | os.PathLike, abstract: Any | None = None) -> Any:
    """Load a pytree saved by :func:`save_tree` as ``abstract`` (shapes, dtypes, shardings;
    needed to get typed keys back), or by default as nested dicts on one local device, whatever
    the device topology it was saved from (keys then come back as ``uint32`` key data)."""
    ocp = _ocp()
    path = Path(path).absolute()
    if not path.exists():
        raise CheckpointError(f"No saved tree at {path}")
    try:
        with ocp.StandardCheckpointer() as ckptr:
            if abstract is None:
                meta = ckptr.metadata(path)
                tree = getattr(getattr(meta, "item_metadata", meta), "tree", meta)
                device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
                target = jax.tree.map(
                    lambda m: jax.ShapeDtypeStruct(m.shape, m.dtype, sharding=device),
                    tree,
                    is_leaf=lambda m: hasattr(m, "shape") and hasattr(m, "dtype"),
                )
                return _plain_empty(ckptr.restore(path, target))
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
