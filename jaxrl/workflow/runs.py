"""Run records on disk, in one place: the run directory (:mod:`jaxrl.workflow.run_dir`), its
spec (:mod:`jaxrl.workflow.spec`), its tidy CSV (:mod:`jaxrl.workflow.metrics_csv`), atomic
writes (:mod:`jaxrl.workflow.atomic_io`) and summaries (:mod:`jaxrl.workflow.summary`), plus
:func:`environment_info`, the software and devices a run ran on (``environment.json``).
"""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
import socket
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from jaxrl.workflow.atomic_io import (
    atomic_open,
    atomic_write,
    current_umask,
    load_npz,
    save_npz,
    write_json,
)
from jaxrl.workflow.metrics_csv import MetricsLog, csv_rows, read_csv, to_csv
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.spec import SPEC_KEYS, RunSpec, diff_specs, load_config_file
from jaxrl.workflow.summary import (
    INDEX_COLUMNS,
    concat_columns,
    count_diverged,
    cumulative_diverged,
    final_scores,
    format_summary,
    format_value,
    iqm_ci,
    plain,
    sort_rows,
    summarize,
    tidy_metrics,
)

_PACKAGES = (
    "jax",
    "jaxlib",
    "flax",
    "optax",
    "chex",
    "orbax-checkpoint",
    "numpy",
    "brax",
    "mujoco",
    "mujoco-mjx",
    "tyro",
    "jax-cuda12-plugin",
)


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
    "SPEC_KEYS",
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
