"""``setup_jax`` and the persistent compilation cache within one process: a second call that
switches the cache off (``--no-compile-cache``) or points it at another folder takes effect
(JAX otherwise keeps the first cache decision of the process); a relaunch that changes only
numeric fields loads every program from the cache (numeric fields are program arguments)."""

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


def test_relaunch_with_other_numeric_values_compiles_nothing(tmp_path, monkeypatch):
    """Two ``jaxrl train`` launches that differ only in numeric fields (``--learning-rate``,
    ``--gamma``): the second finds every program the first stored in the persistent cache
    (JAX's monitoring events) and writes no new entry. (Programs that compile in under the
    cache's 0.1 s minimum are never stored: they compile again in any launch.) In-memory
    caches are cleared in between, as a new process would start without them."""
    from jaxrl.cli import main
    from jaxrl.workflow.sweep import segmented

    cache = tmp_path / "cache"
    monkeypatch.setenv("JAXRL_CACHE_DIR", str(cache))
    events: list[str] = []

    def listen(name: str, **kwargs) -> None:
        events.append(name)

    jax.monitoring.register_event_listener(listen)
    tiny = ["--num-envs", "2", "--unroll-length", "4", "--num-minibatches", "2",
            "--update-epochs", "1", "--total-timesteps", "32", "--hidden-sizes", "8"]  # fmt: skip
    common = ["train", "--algo", "ppo", "--env", "CartPole-v1", "--no-progress", "--no-plots"]

    def launch(name: str, *extra: str) -> tuple[int, int, set[str]]:
        """(cache lookups, cache hits, cache entries after the launch)"""
        jax.clear_caches()
        segmented._EXECUTABLES.items.clear()
        events.clear()
        assert main([*common, *tiny, "--run-dir", str(tmp_path / name), *extra]) == 0
        asked = events.count("/jax/compilation_cache/compile_requests_use_cache")
        return asked, events.count("/jax/compilation_cache/cache_hits"), _entries(cache)

    try:
        _, hits, first = launch("a")
        _, hits_again, second = launch("b", "--learning-rate", "3e-4", "--gamma", "0.9")
    finally:
        jax.monitoring.unregister_event_listener(listen)
    assert hits == 0 and len(first) >= 2, "the first launch compiles and stores init, segment"
    assert second == first, "the second launch stored new programs"
    assert hits_again == len(first), "every stored program is found again"
