"""Run records on disk: atomic writes, the run spec (``config.yaml``), the tidy CSV, the
environment; :class:`RunDir` (``jaxrl.workflow.run_dir``) and the summary functions
(``jaxrl.workflow.summary``) are re-exported here.

Every file but ``metrics.csv`` is written atomically (:func:`atomic_open`): a temporary file in
the same folder, flushed and fsynced, then ``os.replace``\\ d over the target, so a crash
leaves the old file; files get the mode the umask gives (``0o666 & ~umask``).
``metrics.csv`` is appended while the run goes (:class:`MetricsLog`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import io
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.summary import (
    INDEX_COLUMNS,
    concat_columns,
    count_diverged,
    cumulative_diverged,
    final_scores,
    format_summary,
    format_value,
    iqm_ci,
    sort_rows,
    summarize,
    tidy_metrics,
)

# -- atomic writes -----------------------------------------------------------------------


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every platform can open a directory
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def current_umask() -> int:
    """The process's umask (read from /proc where possible: setting it is not thread-safe)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w") -> Iterator[Any]:
    """Open a temporary file next to ``path``; on success fsync it and ``os.replace`` it over
    ``path``; on an exception delete it (``path`` is untouched)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())  # mkstemp makes 0600; give the usual mode
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write(path: str | os.PathLike, data: str | bytes) -> None:
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write(path, json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"Not JSON serialisable: {type(x).__name__}")


def save_npz(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write(path, buf.getvalue())


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


# -- the run spec (config.yaml) ----------------------------------------------------------


def plain(value: Any) -> Any:
    """A config value as plain YAML/JSON data (tuples -> lists, NumPy scalars -> Python)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (str, int, float, bool, type(None))):
        return value
    raise ValueError(f"Cannot store {value!r} ({type(value).__name__}) in a run config")


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Everything that determines a run's results (stored as ``config.yaml``)."""

    algo: str
    env: str
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    num_seeds: int = 1
    seed: int = 0
    grid: dict[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)
    segment_updates: int | None = None  # updates per jitted call (None: automatic)
    fused: bool = False  # one call per chunk, no checkpoints
    chunk_size: int | None = None  # runs per chunk (None: as many as fit)
    eval_every: int = 0  # greedy-policy evaluation every N updates (0: none)
    eval_episodes: int = 0  # episodes per evaluation
    config: dict[str, Any] = dataclasses.field(default_factory=dict)  # every config field

    def to_dict(self) -> dict[str, Any]:
        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def fingerprint(self) -> str:
        """Hash of everything that determines the results (and the carry's layout)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_yaml(self) -> str:
        header = (
            "# jaxrl run config. Re-run with: jaxrl train --config THIS_FILE\n"
            "# (command-line flags override these values)\n"
        )
        return header + yaml.safe_dump(self.to_dict(), sort_keys=False)


SPEC_KEYS = tuple(f.name for f in dataclasses.fields(RunSpec))


def diff_specs(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted names of the entries that differ between two spec dicts."""
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key, "<missing>"), b.get(key, "<missing>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += diff_specs(va, vb, f"{prefix}{key}.")
        elif va != vb:
            out.append(f"{prefix}{key}: {va!r} != {vb!r}")
    return out


def load_config_file(path: str | os.PathLike) -> dict[str, Any]:
    """Read a YAML (or ``.toml``) run config; unknown top-level keys raise ``ValueError``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"Config file {path} does not exist")
    try:
        if path.suffix == ".toml":
            import tomllib

            data = tomllib.loads(path.read_text())
        else:
            data = yaml.safe_load(path.read_text())
    except Exception as exc:
        kind = "TOML" if path.suffix == ".toml" else "YAML"
        raise ValueError(f"Config file {path} is not valid {kind}: {exc}") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ValueError(f"Config file {path} must hold a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise ValueError(
            f"Config file {path}: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(SPEC_KEYS)} (algorithm fields go under 'config:')"
        )
    for key in ("env_kwargs", "grid", "config"):
        if data.get(key) is not None and not isinstance(data[key], dict):
            raise ValueError(f"Config file {path}: {key!r} must be a mapping")
    return data


# -- the tidy CSV ------------------------------------------------------------------------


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
    table = np.genfromtxt(io.StringIO(text), delimiter=",", names=True, dtype=None,
                          encoding="utf-8")  # fmt: skip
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


# -- the environment ---------------------------------------------------------------------

_PACKAGES = (
    "jax", "jaxlib", "flax", "optax", "chex", "orbax-checkpoint", "numpy", "brax", "mujoco",
    "mujoco-mjx", "tyro", "jax-cuda12-plugin",
)  # fmt: skip


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def environment_info() -> dict[str, Any]:
    """Versions, devices, git commit and command line: what is needed to rerun a run."""
    import jax

    versions = {}
    for name in _PACKAGES:
        with contextlib.suppress(metadata.PackageNotFoundError):
            versions[name] = metadata.version(name)
    devices = jax.devices()
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "argv": sys.argv,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "hostname": socket.gethostname(),
        "packages": versions,
        "backend": jax.default_backend(),
        "device_kind": devices[0].device_kind,
        "device_count": len(devices),
        "process_count": jax.process_count(),
        "git_commit": commit,
        "git_dirty": bool(dirty) if dirty is not None else None,
        "jax_config": {
            "jax_enable_x64": bool(jax.config.jax_enable_x64),
            "jax_default_matmul_precision": jax.config.jax_default_matmul_precision,
        },
        "env_vars": {
            k: v
            for k, v in os.environ.items()
            if k.startswith(("XLA_", "JAX_", "JAXRL_")) or k == "CUDA_VISIBLE_DEVICES"
        },
    }


__all__ = [
    "INDEX_COLUMNS",
    "MetricsLog",
    "RunDir",
    "RunSpec",
    "atomic_open",
    "atomic_write",
    "concat_columns",
    "count_diverged",
    "csv_rows",
    "cumulative_diverged",
    "current_umask",
    "diff_specs",
    "environment_info",
    "final_scores",
    "format_summary",
    "format_value",
    "iqm_ci",
    "load_config_file",
    "load_npz",
    "plain",
    "read_csv",
    "save_npz",
    "sort_rows",
    "summarize",
    "tidy_metrics",
    "to_csv",
    "write_json",
]
