"""JAX set-up before a run: multi-host initialisation and the persistent compilation cache.

The run itself is built from its spec by :mod:`jaxrl.workflow.build`."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from jaxrl.cli.multihost import initialize
from jaxrl.cli.options import RunOptions
from jaxrl.cli.preflight import check_writable


def compile_cache_dir() -> Path:
    env = os.environ.get("JAXRL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxrl" / "jax"


def setup_jax(opts: RunOptions, stream=None) -> str | None:
    """Multi-host initialisation and the persistent compilation cache; call before any JAX
    computation. Returns the cache directory in use (``None``: off). A cache directory that
    cannot be written is a warning: the run goes on without the persistent cache."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    initialize(opts)
    before = [getattr(jax.config, name) for name in _CACHE_SETTINGS]
    path = _setup_cache(opts, stream)
    reset = getattr(compilation_cache, "reset_cache", None)  # (public since jax 0.4.26)
    if reset is not None and [getattr(jax.config, n) for n in _CACHE_SETTINGS] != before:
        reset()  # else JAX keeps the process's first decision (on/off, folder) for good
    return path


# JAX's settings of the persistent compilation cache that setup_jax may change.
_CACHE_SETTINGS = (
    "jax_enable_compilation_cache",
    "jax_compilation_cache_dir",
    "jax_persistent_cache_min_compile_time_secs",
    "jax_persistent_cache_min_entry_size_bytes",
)


def _setup_cache(opts: RunOptions, stream) -> str | None:
    import jax

    if not opts.compile_cache:
        if jax.config.jax_compilation_cache_dir:  # set through JAX's own variables
            jax.config.update("jax_enable_compilation_cache", False)
        return None
    path = os.environ.get("JAXRL_CACHE_DIR") or jax.config.jax_compilation_cache_dir
    path = path or str(compile_cache_dir())
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
        check_writable(Path(path), "the compilation cache")
    except (OSError, ValueError) as exc:
        print(
            f"jaxrl: warning: compilation cache {path} is not usable ({exc}); running without "
            "the persistent cache (set JAXRL_CACHE_DIR to a writable folder, or "
            "--no-compile-cache)",
            file=stream or sys.stderr,
        )
        if jax.config.jax_compilation_cache_dir:
            jax.config.update("jax_enable_compilation_cache", False)
        return None
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


__all__ = ["compile_cache_dir", "setup_jax"]
