"""``setup_jax`` and the persistent compilation cache within one process: a second call that
switches the cache off (``--no-compile-cache``) or points it at another folder takes effect
(JAX otherwise keeps the first cache decision of the process)."""

import dataclasses

import jax
import jax.numpy as jnp

from jaxrl.cli.build import setup_jax
from jaxrl.cli.options import RunOptions


def _compile(seed: float) -> None:
    """Compile (and run) a program of its own: the constant makes its HLO new. (Stored
    however short its compilation: the test lowers setup_jax's 0.1 s minimum.)"""
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.block_until_ready(jax.jit(lambda x: jnp.sin(x) * seed + jnp.cos(x) ** 2)(jnp.ones(64)))


def _entries(folder) -> set[str]:
    return {p.name for p in folder.iterdir()} if folder.exists() else set()


def test_cache_on_then_off_then_elsewhere(tmp_path, monkeypatch):
    first, second = tmp_path / "a", tmp_path / "b"
    monkeypatch.setenv("JAXRL_CACHE_DIR", str(first))
    assert setup_jax(RunOptions()) == str(first)
    _compile(1.5)
    written = _entries(first)
    assert written, "the cache was on: the program is stored"
    assert setup_jax(dataclasses.replace(RunOptions(), compile_cache=False)) is None
    _compile(2.5)
    assert _entries(first) == written, "--no-compile-cache: nothing more is stored"
    monkeypatch.setenv("JAXRL_CACHE_DIR", str(second))
    jax.config.update("jax_compilation_cache_dir", None)  # (else the folder in use is kept)
    assert setup_jax(RunOptions()) == str(second)
    _compile(3.5)
    assert _entries(second) and _entries(first) == written
