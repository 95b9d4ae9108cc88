"""The tidy metrics table as CSV: formatting rows that read back to the same values, reading
a file that may still be written to, and :class:`MetricsLog`, the ``metrics.csv`` a run
appends to while it goes."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def _format_column(x: np.ndarray) -> list[str]:
    """Shortest strings that read back as the same values (float32 stays float32-exact)."""
    if np.issubdtype(x.dtype, np.integer) or x.dtype == bool:
        return [str(v) for v in x.astype(np.int64).tolist()]
    if x.dtype == np.float32:
        return [str(v) for v in x]
    if np.issubdtype(x.dtype, np.floating):
        return [repr(v) for v in x.astype(np.float64).tolist()]
    return [str(v) for v in x.tolist()]


def csv_rows(columns: Mapping[str, np.ndarray]) -> str:
    """The data lines of ``columns`` (no header), each ending in a newline."""
    formatted = [_format_column(np.asarray(v)) for v in columns.values()]
    return "".join(",".join(row) + "\n" for row in zip(*formatted, strict=True))


def to_csv(columns: Mapping[str, np.ndarray]) -> str:
    return ",".join(columns) + "\n" + csv_rows(columns)


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a tidy CSV; a last line without its newline (a write in progress) is left out."""
    text = Path(path).read_text(encoding="utf-8")
    text = text[: text.rfind("\n") + 1]
    lines = text.splitlines()
    if not lines:
        return {}
    names = lines[0].split(",")
    if len(lines) == 1:
        return {name: np.zeros(0) for name in names}
    table = np.genfromtxt(
        io.StringIO(text), delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    return {name: np.atleast_1d(table[name]) for name in table.dtype.names}


class MetricsLog:
    """``metrics.csv`` written while the run goes: each block of rows is appended and fsynced,
    and :meth:`append` returns the committed size, which the caller records (checkpoint
    meta); :meth:`truncate` cuts the file back to such a size on resume, so the file is always
    a prefix of the finished run's (readers skip an incomplete last line)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    def size(self) -> int:
        return self.path.stat().st_size if self.path.exists() else 0

    def truncate(self, nbytes: int) -> None:
        if self.size() > nbytes:
            with open(self.path, "r+b") as f:
                f.truncate(nbytes)
                f.flush()
                os.fsync(f.fileno())

    def header(self) -> list[str] | None:
        if self.size() == 0:
            return None
        with open(self.path, encoding="utf-8") as f:
            line = f.readline()
        return line.rstrip("\n").split(",") if line.endswith("\n") else None

    def append(self, columns: Mapping[str, np.ndarray], text: bytes | None = None) -> int:
        """Append the rows of ``columns`` (the header first when the file is empty); returns
        the file's size once they are on disk. ``text``: those bytes already formatted by the
        caller (:func:`to_csv` for an empty file, else :func:`csv_rows`, UTF-8), written as
        they are instead of formatting the rows again."""
        header = self.header()
        if header is None:
            self.truncate(0)
        elif header != list(columns):
            raise ValueError(f"{self.path} has columns {header}, the new rows {list(columns)}")
        if text is None:
            text = (to_csv(columns) if header is None else csv_rows(columns)).encode("utf-8")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "ab") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        return self.size()


__all__ = ["MetricsLog", "csv_rows", "read_csv", "to_csv"]
