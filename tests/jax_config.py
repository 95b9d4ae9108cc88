"""Context managers around JAX's configuration, shared by ``conftest.py`` and the tests.

* ``restored_jax_config``: undo what code changes in JAX's configuration (the suite-wide
  fixture, and the docs test, which isolates every block).
* ``default_emitters``: compile with XLA:CPU's default fusion emitters (the tests marked
  ``default_emitters``; see ``conftest.py``).
* ``suite_backend``: the backend the suite's processes will run on, found before any of them
  starts JAX's backends (CPU-only XLA flags may only be set where it is the CPU).
* ``cpu_compile_options``: per-``jit`` compiler options that speed up XLA:CPU, empty elsewhere."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import subprocess
import sys

DEFAULT_EMITTERS = {"xla_cpu_use_fusion_emitters": True}
# PJRT plugins that give JAX a backend other than the CPU (jaxlib itself has only the CPU).
_ACCELERATOR_PLUGINS = ("jax_plugins", "jax_cuda12_plugin", "jax_cuda13_plugin", "libtpu")


def suite_backend() -> str:
    """``"cpu"``, ``"gpu"`` or ``"tpu"``: the backend JAX will choose in the suite's processes,
    found without starting JAX's backends in this one (XLA_FLAGS must be final before that).

    Read from ``JAXRL_TEST_BACKEND`` if set (the pytest controller sets it for its workers),
    else from ``JAX_PLATFORMS``; with no accelerator plugin installed it is the CPU; otherwise a
    short subprocess asks JAX (about 2 s, once per test session)."""
    known = os.environ.get("JAXRL_TEST_BACKEND")
    if known:
        return known
    platforms = os.environ.get("JAX_PLATFORMS", "").split(",")[0].strip().lower()
    if platforms:
        return {"cuda": "gpu", "rocm": "gpu"}.get(platforms, platforms)
    if not any(importlib.util.find_spec(name) for name in _ACCELERATOR_PLUGINS):
        return "cpu"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    probe = subprocess.run(
        [sys.executable, "-c", "import jax; print(jax.default_backend())"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if probe.returncode != 0:
        raise RuntimeError(f"could not start JAX to find its backend:\n{probe.stderr[-2000:]}")
    return probe.stdout.strip().splitlines()[-1]


def only_on_cpu(reason: str):
    """Mark a test of a CPU-only mechanism (XLA:CPU flags, host devices): skipped with
    ``reason`` where the suite runs on another backend."""
    import pytest

    backend = suite_backend()
    return pytest.mark.skipif(backend != "cpu", reason=f"CPU only ({backend} here): {reason}")


def cpu_compile_options(**options) -> dict:
    """``options`` (XLA:CPU compiler options for ``jax.jit(..., compiler_options=...)``) when
    JAX's backend is the CPU, else ``{}``: a GPU compiler rejects CPU options
    (``INVALID_ARGUMENT: No such compile option``)."""
    import jax

    return dict(options) if jax.default_backend() == "cpu" else {}


@contextlib.contextmanager
def restored_jax_config():
    """Undo the changes made meanwhile to JAX's configuration (``jax.config.values``).

    ``jaxrl train`` run in-process points JAX's persistent compilation cache at
    ``~/.cache/jaxrl/jax`` (or switches it off with ``--no-cache``): every later compilation
    in the process would then read and write that folder. The cache is reset too when one of
    its settings changed, so it is closed."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    before = dict(jax.config.values)
    try:
        yield
    finally:
        changed = [k for k, v in jax.config.values.items() if k in before and before[k] != v]
        for name in changed:
            jax.config.update(name, before[name])
        if any("cache" in name for name in changed):
            compilation_cache.reset_cache()


@contextlib.contextmanager
def compile_options(options: dict):
    """Add ``options`` (XLA options) to every compilation meanwhile; options that a
    ``jax.jit(..., compiler_options=...)`` sets itself win. JAX's in-memory caches are cleared
    on entry and exit, so no program compiled without them is reused inside, and none
    compiled inside is reused after."""
    import inspect

    import jax
    from jax._src import compiler  # JAX's own hook for per-compilation XLA options

    original = compiler.get_compile_options
    if "env_options_overrides" not in inspect.signature(original).parameters:
        raise RuntimeError("jax._src.compiler.get_compile_options changed: update conftest")

    def with_options(*args, env_options_overrides=None, **kwargs):
        merged = {**options, **(env_options_overrides or {})}
        return original(*args, env_options_overrides=merged, **kwargs)

    jax.clear_caches()
    compiler.get_compile_options = with_options
    try:
        yield
    finally:
        compiler.get_compile_options = original
        jax.clear_caches()


def default_emitters():
    """Compile everything with XLA:CPU's default fusion emitters meanwhile
    (:func:`compile_options` with :data:`DEFAULT_EMITTERS`)."""
    return compile_options(DEFAULT_EMITTERS)
