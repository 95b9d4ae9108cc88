"""A run directory on disk: its paths, its marker, and which files in it jaxrl wrote.

Layout::

    .jaxrl-run         marker (JSON: run id, creation time, the entries jaxrl writes); only a
                       folder holding it is a run directory that --overwrite may replace
    .jaxrl-lock        advisory lock of the process training in it (its PID inside)
    config.yaml        RunSpec: algorithm, env, grid, seeds, segmenting, every config field
                       (re-runnable: ``jaxrl train --config RUN_DIR/config.yaml``)
    environment.json   package versions, devices, git commit, command line
    checkpoints/       orbax checkpoints of the chunk in progress (jaxrl.workflow.checkpoint)
    chunks/            chunk_0000.npz: metrics of each finished chunk ([runs, updates])
    final/             chunk_0000/: final carry of each finished chunk (orbax)
    metrics.csv        tidy table, one row per configuration x seed x update, appended while
                       the run goes (always a prefix of the finished run's table)
    metrics.npz        the same columns once the run is complete (metrics.parquet with pyarrow)
    summary.json       final return per configuration (mean, 95% CI, IQM), divergence, timings
    plots/             learning curves and aggregate bars (jaxrl.workflow.plotting)
    eval.json          written by ``jaxrl eval``
"""

from __future__ import annotations

import datetime
import json
import os
import re
import shutil
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from jaxrl.workflow.atomic_io import atomic_write, load_npz, save_npz, write_json
from jaxrl.workflow.metrics_csv import read_csv
from jaxrl.workflow.spec import load_config_file

MARKER = ".jaxrl-run"
LOCK = ".jaxrl-lock"

# Top-level entries jaxrl writes. Folders marked True are written wholesale by a library
# (orbax, tensorboardX); the others may hold only the files named by their pattern.
ENTRIES: dict[str, bool | str] = {
    MARKER: False,
    LOCK: False,
    "config.yaml": False,
    "environment.json": False,
    "metrics.csv": False,
    "metrics.npz": False,
    "metrics.parquet": False,
    "summary.json": False,
    "eval.json": False,
    "checkpoints": True,
    "final": True,
    "tensorboard": True,
    "chunks": r"chunk_\d{4,}\.npz",
    "plots": r"[\w.-]+\.png",
}


def _is_temp(name: str, pattern: str) -> bool:
    """A temporary file of :func:`jaxrl.workflow.atomic_io.atomic_open` for a name matching ``pattern``."""
    m = re.fullmatch(r"\.(.+)\.[^.]+\.tmp", name)
    return bool(m and re.fullmatch(pattern, m.group(1)))


class RunDir:
    """Paths and readers/writers of one run directory."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    marker = property(lambda self: self.path / MARKER)
    lock = property(lambda self: self.path / LOCK)
    config = property(lambda self: self.path / "config.yaml")
    environment = property(lambda self: self.path / "environment.json")
    checkpoints = property(lambda self: self.path / "checkpoints")
    chunks = property(lambda self: self.path / "chunks")
    final = property(lambda self: self.path / "final")
    metrics_csv = property(lambda self: self.path / "metrics.csv")
    metrics_npz = property(lambda self: self.path / "metrics.npz")
    summary = property(lambda self: self.path / "summary.json")
    eval_json = property(lambda self: self.path / "eval.json")
    plots = property(lambda self: self.path / "plots")
    tensorboard = property(lambda self: self.path / "tensorboard")

    def chunk_file(self, chunk: int) -> Path:
        return self.chunks / f"chunk_{chunk:04d}.npz"

    def final_dir(self, chunk: int) -> Path:
        return self.final / f"chunk_{chunk:04d}"

    def finished_chunks(self) -> dict[int, Path]:
        if not self.chunks.is_dir():
            return {}
        return {int(p.stem.split("_")[1]): p for p in sorted(self.chunks.glob("chunk_*.npz"))}

    # -- the marker and ownership ----------------------------------------------------------
    def is_run_dir(self) -> bool:
        return self.marker.is_file()

    def read_marker(self) -> dict[str, Any]:
        try:
            data = json.loads(self.marker.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{self.marker} is unreadable ({exc})") from None
        if not isinstance(data, dict) or "run_id" not in data:
            raise ValueError(f"{self.marker} is not a jaxrl run marker")
        return data

    def write_marker(self) -> dict[str, Any]:
        from jaxrl import __version__

        data = {
            "jaxrl_run": 1,
            "run_id": uuid.uuid4().hex,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "jaxrl_version": __version__,
            "files": sorted(ENTRIES),
        }
        write_json(self.marker, data)
        return data

    def foreign_files(self) -> list[str]:
        """Paths (relative) in the directory that jaxrl did not write."""
        if not self.path.is_dir():
            return []
        out = []
        for entry in sorted(self.path.iterdir()):
            name = entry.name
            kind = ENTRIES.get(name)
            if kind is None:
                if not any(_is_temp(name, re.escape(k)) for k in ENTRIES):
                    out.append(name)
            elif kind is False:
                if entry.is_dir() and not entry.is_symlink():
                    out.append(f"{name}/")
            elif kind is True:
                if not entry.is_dir() or entry.is_symlink():
                    out.append(name)
            elif not entry.is_dir() or entry.is_symlink():
                out.append(name)
            else:
                for sub in sorted(entry.iterdir()):
                    ok = sub.is_file() and not sub.is_symlink()
                    if not (ok and (re.fullmatch(kind, sub.name) or _is_temp(sub.name, kind))):
                        out.append(f"{name}/{sub.name}")
        return out

    def check_replaceable(self) -> None:
        """``ValueError`` unless :meth:`remove_contents` may run: the folder holds the marker
        and nothing that jaxrl did not write."""
        if not self.is_run_dir():
            raise ValueError(
                f"--overwrite refuses to delete {self.path}: not a jaxrl run directory "
                f"(no {MARKER} marker)"
            )
        foreign = self.foreign_files()
        if foreign:
            raise ValueError(
                f"--overwrite refuses to delete {self.path}: it holds files jaxrl did not "
                f"write: {', '.join(foreign)}"
            )

    def remove_contents(self) -> None:
        """Delete what jaxrl wrote here (not the lock file), after :meth:`check_replaceable`."""
        self.check_replaceable()
        for entry in self.path.iterdir():
            if entry.name == LOCK:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()

    # -- readers and writers ---------------------------------------------------------------
    def read_spec(self) -> dict[str, Any]:
        if not self.config.is_file():
            raise ValueError(f"{self.path} is not a jaxrl run directory (no config.yaml)")
        return load_config_file(self.config)

    def write_spec(self, spec: Any) -> None:
        atomic_write(self.config, spec.to_yaml())

    def write_metrics(self, columns: Mapping[str, np.ndarray], parquet: bool = True) -> None:
        """The finished table as ``metrics.npz`` (and ``metrics.parquet`` with pyarrow);
        ``metrics.csv`` is written while the run goes (:class:`jaxrl.workflow.metrics_csv.MetricsLog`)."""
        import io

        save_npz(self.metrics_npz, columns)
        if parquet:
            try:
                import pyarrow as pa
                import pyarrow.parquet as pq
            except ImportError:
                return
            buf = io.BytesIO()
            pq.write_table(pa.table({k: np.asarray(v) for k, v in columns.items()}), buf)
            atomic_write(self.path / "metrics.parquet", buf.getvalue())

    def read_metrics(self) -> dict[str, np.ndarray]:
        """The finished table, or the rows written so far by a running or stopped run."""
        if self.metrics_npz.is_file():
            return load_npz(self.metrics_npz)
        if self.metrics_csv.is_file():
            columns = read_csv(self.metrics_csv)
            if columns and len(next(iter(columns.values()))):
                return columns
        raise ValueError(f"{self.path} has no metrics yet (metrics.csv)")


__all__ = ["ENTRIES", "LOCK", "MARKER", "RunDir"]
