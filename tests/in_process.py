"""Running a ``python -m`` entry point inside the test process."""

from __future__ import annotations

import os
import runpy
import sys
import warnings
from unittest import mock


def pythonpath(root) -> str:
    """``PYTHONPATH`` for a subprocess: the repository first, then the caller's (packages
    installed there, e.g. with ``pip install --target``, stay importable)."""
    rest = os.environ.get("PYTHONPATH", "")
    return os.pathsep.join([str(root), *([rest] if rest else [])])


def run_as_main(module: str, args: list[str], env: dict[str, str] | None = None) -> None:
    """``python -m module *args`` run by ``runpy`` in this test process (the suite's XLA flags
    are the GPU report's --quick ones), so a benchmark does not pay JAX's imports again."""
    with (
        mock.patch.object(sys, "argv", [module, *args]),
        mock.patch.dict(os.environ, env or {}),
        warnings.catch_warnings(),
    ):
        # re-running a module the tests imported too, as __main__ (a fresh copy: harmless)
        warnings.filterwarnings("ignore", ".*found in sys.modules after import", RuntimeWarning)
        runpy.run_module(module, run_name="__main__", alter_sys=True)
