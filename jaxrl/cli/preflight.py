"""Checks and figures before anything compiles: writable outputs, the size of a sweep and the
disk it will take (``jaxrl train`` refuses, exit 2, when that exceeds the free space)."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

# Bytes per (run, update, column) cell of the metrics: CSV text (~12), metrics.npz (8),
# metrics.parquet (~8), the chunk's npz and checkpoint histories (4 each).
CELL_BYTES = 36


def format_bytes(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def existing_ancestor(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_writable(path: Path, what: str) -> None:
    """Raise ``ValueError`` unless a file can be created in ``path`` (or, when it does not
    exist yet, in the nearest existing folder above it, and that folder is a folder)."""
    target = Path(path)
    probe_dir = target if target.exists() else existing_ancestor(target)
    if not probe_dir.is_dir():
        raise ValueError(f"Cannot write {what} {target}: {probe_dir} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=probe_dir, prefix=".jaxrl-probe-"):
            pass
    except OSError as exc:
        raise ValueError(
            f"Cannot write {what} {target}: {probe_dir} is not writable ({exc.strerror or exc})"
        ) from None


def check_run_dir(rd: Any, resume: bool, overwrite: bool) -> None:
    """Refuse, before anything is written, what would lose data or fail late: a missing or
    unwritable run directory on resume; an unwritable output; an existing directory without
    ``overwrite``; with it, one that is not a run directory or holds files jaxrl did not write.
    """
    from jaxrl.workflow.run_dir import LOCK

    if resume:
        if not rd.path.is_dir():
            raise ValueError(f"--resume {rd.path}: no such run directory")
        for path in (rd.path, rd.checkpoints, rd.chunks, rd.final, rd.plots):
            if path.is_dir():
                check_writable(path, "the run directory" if path == rd.path else "folder")
        return
    check_writable(rd.path, "the run directory")
    contents = [p.name for p in rd.path.iterdir()] if rd.path.is_dir() else []
    if not [name for name in contents if name != LOCK]:
        return
    if not overwrite:
        raise ValueError(
            f"Run directory {rd.path} already exists: continue it with --resume {rd.path}, "
            "replace it with --overwrite, or pick another --run-dir"
        )
    rd.check_replaceable()


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The size of a run, computed from shapes only (nothing is compiled)."""

    num_points: int
    num_seeds: int
    num_groups: int
    num_updates: int  # the largest group's
    carry_bytes: int  # per run, the largest group's
    checkpoint_bytes: int
    final_bytes: int
    metrics_bytes: int

    @property
    def runs(self) -> int:
        return self.num_points * self.num_seeds

    @property
    def disk_bytes(self) -> int:
        return self.checkpoint_bytes + self.final_bytes + self.metrics_bytes

    def describe(self) -> str:
        groups = f", {self.num_groups} structural groups" if self.num_groups > 1 else ""
        return (
            f"{self.runs:,} runs ({self.num_points:,} configs x {self.num_seeds:,} seeds{groups}),"
            f" up to {self.num_updates:,} updates each; disk ~{format_bytes(self.disk_bytes)} "
            f"(checkpoints {format_bytes(self.checkpoint_bytes)}, final carries "
            f"{format_bytes(self.final_bytes)}, metrics {format_bytes(self.metrics_bytes)})"
        )


def _tree_bytes(tree: Any) -> int:
    """Bytes of a tree of shapes as stored (typed keys as their key data)."""
    import jax

    from jaxrl.workflow.checkpoint import to_storable

    tree = jax.eval_shape(to_storable, tree)
    return sum(math.prod(x.shape) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree))


def estimate_run(make_trainer, base_config: Any, grid: dict, opts: Any, spec: Any) -> Estimate:
    """Carry and metric shapes of one run per structural group (``jax.eval_shape``), scaled
    to the sweep: ``keep_checkpoints + 1`` checkpoints of the largest chunk (orbax keeps
    the old ones until a new one is complete), every run's final carry, and the metrics."""
    import jax

    from jaxrl.workflow.sweep import normalize_grid, points, structural_fields

    grid = normalize_grid(base_config, grid)
    structural = structural_fields(base_config, grid)
    groups = points({n: grid[n] for n in structural})
    num_points = math.prod(len(v) for v in grid.values())
    per_group = num_points // max(1, len(groups))
    carry_bytes, num_updates, columns = 0, 0, 0
    for static in groups:
        trainer = make_trainer(dataclasses.replace(base_config, **static))
        carry = jax.eval_shape(trainer.init, jax.random.key(0))
        _, metrics = jax.eval_shape(trainer.update, carry)
        carry_bytes = max(carry_bytes, _tree_bytes(carry))
        num_updates = max(num_updates, trainer.num_updates)
        columns = max(columns, len(metrics) + len(grid) + 4)
    runs = num_points * spec.num_seeds
    chunk = min(spec.chunk_size or per_group * spec.num_seeds, per_group * spec.num_seeds)
    checkpoints = 0
    if not spec.fused:
        history = chunk * num_updates * columns * 4
        checkpoints = (opts.keep_checkpoints + 1) * (chunk * carry_bytes + history)
    final = runs * carry_bytes if opts.save_final else 0
    metrics = runs * num_updates * columns * CELL_BYTES
    return Estimate(
        num_points, spec.num_seeds, len(groups), num_updates, carry_bytes, checkpoints,
        final, metrics,
    )  # fmt: skip


def folder_bytes(path: Path) -> int:
    total = 0
    for root, _, files in os.walk(path):
        for name in files:
            with contextlib.suppress(OSError):
                total += os.lstat(os.path.join(root, name)).st_size
    return total


def check_disk(estimate: Estimate, run_dir: Path, force: bool) -> tuple[int, int]:
    """``(bytes still needed, free bytes)``; ``ValueError`` with the figures when they do not
    fit, unless ``force``."""
    have = folder_bytes(run_dir) if run_dir.is_dir() else 0
    need = max(0, estimate.disk_bytes - have)
    free = shutil.disk_usage(existing_ancestor(run_dir)).free
    if need > free and not force:
        raise ValueError(
            f"This run needs about {format_bytes(need)} of disk and {existing_ancestor(run_dir)} "
            f"has {format_bytes(free)} free: {estimate.describe()}. Use fewer seeds or grid "
            "points, --keep-checkpoints 1, --no-save-final, or --force to start anyway"
        )
    return need, free


__all__ = [
    "Estimate",
    "check_disk",
    "check_run_dir",
    "check_writable",
    "estimate_run",
    "format_bytes",
]
