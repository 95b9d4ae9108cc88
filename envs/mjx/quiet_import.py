"""``mujoco.mjx``, imported without the notice of its optional Warp backend.

Importing ``mujoco.mjx`` imports ``mujoco.mjx.warp``, which prints ``Failed to import warp:
...`` and ``Failed to import mujoco_warp: ...`` to stdout when ``warp-lang`` is not installed.
These envs build their models with ``impl="jax"`` and never use Warp; a model asked for with
``impl="warp"`` still fails with MuJoCo's own error (``warp-lang is not installed``).
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Iterator

# The lines mujoco.mjx.warp prints when its optional dependencies are missing.
WARP_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")


@contextlib.contextmanager
def without_warp_notice() -> Iterator[None]:
    """Inside the block, stdout is collected; on leaving it, every line but the
    :data:`WARP_NOTICES` goes on to the stdout of before (stderr is left alone)."""
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            yield
    finally:
        lines = captured.getvalue().splitlines(keepends=True)
        sys.stdout.write("".join(line for line in lines if not line.startswith(WARP_NOTICES)))


with without_warp_notice():
    from mujoco import mjx

__all__ = ["WARP_NOTICES", "mjx", "without_warp_notice"]
