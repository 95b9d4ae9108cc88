"""Context managers around JAX's configuration, shared by ``conftest.py`` and the tests.

* ``restored_jax_config``: undo what code changes in JAX's configuration (the suite-wide
  fixture, and the docs test, which isolates every block).
* ``default_emitters``: compile with XLA:CPU's default fusion emitters (the tests marked
  ``default_emitters``; see ``conftest.py``)."""

from __future__ import annotations

import contextlib

DEFAULT_EMITTERS = {"xla_cpu_use_fusion_emitters": True}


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
def default_emitters():
    """Compile everything with XLA:CPU's default fusion emitters meanwhile (an option added to
    every compilation; options a ``jax.jit(..., compiler_options=...)`` sets itself win).
    JAX's in-memory caches are cleared on entry and exit, so no program compiled under the
    other code generator is reused inside, and none compiled inside is reused after."""
    import inspect

    import jax
    from jax._src import compiler  # JAX's own hook for per-compilation XLA options

    original = compiler.get_compile_options
    if "env_options_overrides" not in inspect.signature(original).parameters:
        raise RuntimeError("jax._src.compiler.get_compile_options changed: update conftest")

    def with_default_emitters(*args, env_options_overrides=None, **kwargs):
        options = {**DEFAULT_EMITTERS, **(env_options_overrides or {})}
        return original(*args, env_options_overrides=options, **kwargs)

    jax.clear_caches()
    compiler.get_compile_options = with_default_emitters
    try:
        yield
    finally:
        compiler.get_compile_options = original
        jax.clear_caches()
