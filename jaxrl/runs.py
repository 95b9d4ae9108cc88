"""Run directories: the resolved spec, the environment, tidy metrics and a summary, on disk.

Layout of a run directory::

    config.yaml        RunSpec: algorithm, env, grid, seeds, segmenting, every config field
                       (re-runnable: ``jaxrl train --config RUN_DIR/config.yaml``)
    environment.json   package versions, devices, git commit, command line
    checkpoints/       orbax checkpoints of the chunk in progress (jaxrl.checkpoint)
    chunks/            chunk_0000.npz: metrics of each finished chunk ([runs, updates])
    final/             chunk_0000/: final carry of each finished chunk (orbax)
    metrics.csv        tidy table: one row per configuration x seed x update
    metrics.npz        the same columns, for fast loading (metrics.parquet with pyarrow)
    summary.json       final return per configuration (mean, 95% CI, IQM), timings, steps/s
    plots/             learning curves and aggregate bars (jaxrl.plotting)

Every file is written atomically (:func:`atomic_open`): a temporary file in the same folder,
flushed and fsynced, then ``os.replace``\\ d over the target, so a crash leaves the old file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import io
import itertools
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

from jaxrl.stats import aggregate

# -- atomic writes -----------------------------------------------------------------------


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every platform can open a directory
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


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


# -- the run directory -------------------------------------------------------------------


class RunDir:
    """Paths and readers/writers of one run directory."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    config = property(lambda self: self.path / "config.yaml")
    environment = property(lambda self: self.path / "environment.json")
    checkpoints = property(lambda self: self.path / "checkpoints")
    chunks = property(lambda self: self.path / "chunks")
    final = property(lambda self: self.path / "final")
    metrics_csv = property(lambda self: self.path / "metrics.csv")
    metrics_npz = property(lambda self: self.path / "metrics.npz")
    summary = property(lambda self: self.path / "summary.json")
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

    def read_spec(self) -> dict[str, Any]:
        if not self.config.is_file():
            raise ValueError(f"{self.path} is not a jaxrl run directory (no config.yaml)")
        return load_config_file(self.config)

    def write_spec(self, spec: RunSpec) -> None:
        atomic_write(self.config, spec.to_yaml())

    def write_metrics(self, columns: Mapping[str, np.ndarray], parquet: bool = True) -> None:
        save_npz(self.metrics_npz, columns)
        atomic_write(self.metrics_csv, to_csv(columns))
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
        if self.metrics_npz.is_file():
            return load_npz(self.metrics_npz)
        if self.metrics_csv.is_file():
            return read_csv(self.metrics_csv)
        raise ValueError(f"{self.path} has no metrics yet (metrics.csv)")


# -- tidy metrics ------------------------------------------------------------------------

INDEX_COLUMNS = ("config", "seed", "update")


def tidy_metrics(
    grid: Mapping[str, tuple[float, ...]], num_seeds: int, metrics: Mapping[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """Columns of the tidy table: one row per (configuration, seed, update).

    Args:
      grid: ``{field: values}``; configurations are its product in ``itertools.product`` order.
      metrics: ``{name: [num_configs * num_seeds, num_updates]}`` in the sweep's flat order
        (configuration-major, seed-minor).

    Returns ``config`` (index), one column per grid field, ``seed``, ``update`` (1-based count
    of updates done), ``env_steps``, then the other metrics (renamed ``metric_<name>`` where a
    name clashes with an index or grid column).
    """
    points = list(itertools.product(*grid.values()))
    total, num_updates = np.shape(next(iter(metrics.values())))
    if total != len(points) * num_seeds:
        raise ValueError(f"{total} runs, expected {len(points)} configs x {num_seeds} seeds")
    config = np.repeat(np.arange(len(points)), num_seeds * num_updates)
    cols: dict[str, np.ndarray] = {"config": config}
    for j, name in enumerate(grid):
        cols[name] = np.asarray([p[j] for p in points])[config]
    cols["seed"] = np.tile(np.repeat(np.arange(num_seeds), num_updates), len(points))
    cols["update"] = np.tile(np.arange(1, num_updates + 1), len(points) * num_seeds)
    names = sorted(metrics, key=lambda k: (k != "env_steps", k))
    for name in names:
        col = name if name not in cols else f"metric_{name}"
        cols[col] = np.asarray(metrics[name]).reshape(-1)
    return cols


def _format_column(x: np.ndarray) -> list[str]:
    """Shortest strings that read back as the same values (float32 stays float32-exact)."""
    if np.issubdtype(x.dtype, np.integer) or x.dtype == bool:
        return [str(v) for v in x.astype(np.int64).tolist()]
    if x.dtype == np.float32:
        return [str(v) for v in x]
    return [repr(v) for v in x.astype(np.float64).tolist()]


def to_csv(columns: Mapping[str, np.ndarray]) -> str:
    formatted = [_format_column(np.asarray(v)) for v in columns.values()]
    lines = [",".join(columns)] + [",".join(row) for row in zip(*formatted, strict=True)]
    return "\n".join(lines) + "\n"


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    table = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    return {name: np.atleast_1d(table[name]) for name in table.dtype.names}


# -- summary -----------------------------------------------------------------------------


def iqm_ci(x: np.ndarray, num_resamples: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of the interquartile mean of ``x`` ``[seeds]``."""
    from jaxrl.stats import iqm

    x = np.asarray(x, np.float64)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    idx = np.random.default_rng(seed).integers(0, x.size, size=(num_resamples, x.size))
    lo, hi = np.percentile(iqm(x[idx], axis=1), [2.5, 97.5])
    return float(lo), float(hi)


def final_scores(
    columns: Mapping[str, np.ndarray], metric: str = "episode_return", fraction: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Per (config, seed): the NaN-ignoring mean of ``metric`` over the last ``fraction`` of
    updates. Returns ``(config_ids [C], scores [C, S])``."""
    config, seed, update = (np.asarray(columns[k]) for k in INDEX_COLUMNS)
    value = np.asarray(columns[metric], np.float64)
    total = int(update.max())
    last = update > total - max(1, round(total * fraction))
    configs, seeds = np.unique(config), np.unique(seed)
    scores = np.full((configs.size, seeds.size), np.nan)
    for i, c in enumerate(configs):
        for j, s in enumerate(seeds):
            v = value[(config == c) & (seed == s) & last]
            if np.any(~np.isnan(v)):
                scores[i, j] = np.nanmean(v)
    return configs, scores


def summarize(
    columns: Mapping[str, np.ndarray],
    grid_names: tuple[str, ...],
    metric: str = "episode_return",
    fraction: float = 0.1,
) -> list[dict[str, Any]]:
    """Final ``metric`` per configuration: mean, stderr, 95% bootstrap CI, IQM with its CI."""
    if metric not in columns:
        return []
    configs, scores = final_scores(columns, metric, fraction)
    agg = aggregate(scores, axis=1)
    config = np.asarray(columns["config"])
    rows = []
    for i, c in enumerate(configs):
        first = int(np.argmax(config == c))
        lo, hi = iqm_ci(scores[i])
        rows.append(
            {
                "config": int(c),
                **{name: plain(np.asarray(columns[name])[first]) for name in grid_names},
                "num_seeds": int(agg.count[i]),
                "mean": float(agg.mean[i]),
                "stderr": float(agg.stderr[i]),
                "ci_low": float(agg.ci_low[i]),
                "ci_high": float(agg.ci_high[i]),
                "iqm": float(agg.iqm[i]),
                "iqm_ci_low": lo,
                "iqm_ci_high": hi,
            }
        )
    return rows


def format_summary(rows: list[dict[str, Any]], grid_names: tuple[str, ...], metric: str) -> str:
    """A Markdown table of :func:`summarize` rows."""
    head = ["config", *grid_names, "seeds", f"final {metric} mean [95% CI]", "IQM [95% CI]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["config"]), *(f"{r[n]:g}" for n in grid_names), str(r["num_seeds"])]
        cells.append(f"{r['mean']:.4g} [{r['ci_low']:.4g}, {r['ci_high']:.4g}]")
        cells.append(f"{r['iqm']:.4g} [{r['iqm_ci_low']:.4g}, {r['iqm_ci_high']:.4g}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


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
    "RunDir",
    "RunSpec",
    "atomic_open",
    "atomic_write",
    "diff_specs",
    "environment_info",
    "final_scores",
    "format_summary",
    "iqm_ci",
    "load_config_file",
    "load_npz",
    "plain",
    "read_csv",
    "save_npz",
    "summarize",
    "tidy_metrics",
    "to_csv",
    "write_json",
]
