"""``restored_jax_config``: undo what code changes in JAX's configuration (shared by the
suite-wide fixture in ``conftest.py`` and the docs test, which isolates every block)."""

from __future__ import annotations

import contextlib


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
