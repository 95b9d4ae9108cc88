"""Building a run from its spec: JAX set-up (multi-host, compilation cache), the environment,
the learner's ``config -> Trainer`` (with in-program evaluation) and the segmented sweep."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

from jaxrl.cli.args import RunOptions


def compile_cache_dir() -> Path:
    env = os.environ.get("JAXRL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxrl" / "jax"


def setup_jax(opts: RunOptions, stream=None) -> str | None:
    """Multi-host initialisation and the persistent compilation cache; call before any JAX
    computation. Returns the cache directory in use (``None``: off). A cache directory that
    cannot be written is a warning: the run goes on without the persistent cache."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    from jaxrl.cli.multihost import initialize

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
        from jaxrl.cli.preflight import check_writable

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


def make_env(name: str, kwargs: dict[str, Any]):
    import envs

    try:
        return envs.make(name, **kwargs)
    except TypeError as exc:
        raise ValueError(
            f"Environment {name!r} does not take these keyword arguments: {exc}"
        ) from None


def make_trainer_fn(spec):
    """``config -> Trainer`` of the spec's learner on its environment, with the greedy-policy
    evaluation of ``spec.eval_every`` wrapped around it (:func:`jaxrl.evaluate.with_evaluation`)."""
    from jaxrl.cli.args import resolve_algorithm

    algo = resolve_algorithm(spec.algo)
    env, env_params = make_env(spec.env, spec.env_kwargs)
    if not spec.eval_every:
        return lambda cfg: algo.make_train(cfg, env, env_params)
    from jaxrl.cli.preflight import EVAL_MAX_STEPS
    from jaxrl.evaluate import with_evaluation

    make_policy = policy_maker(algo)

    def make(cfg):
        trainer = algo.make_train(cfg, env, env_params)
        act = make_policy(cfg, env, env_params)
        return with_evaluation(
            trainer, act, env, env_params, spec.eval_every, spec.eval_episodes, EVAL_MAX_STEPS
        )

    return make


def policy_maker(algo):
    make_policy = getattr(algo, "make_policy", None) or getattr(algo.module, "make_policy", None)
    if make_policy is None:
        raise ValueError(
            f"--algo {algo.name} has no make_policy(config, env, env_params), which evaluation "
            "needs"
        )
    return make_policy


def base_config(spec):
    from jaxrl.cli.args import config_from_dict, resolve_algorithm

    return config_from_dict(resolve_algorithm(spec.algo).config_cls, spec.config, "config.yaml")


def build_sweep(spec, config, progress=None, progress_interval: int = 0):
    from jaxrl.workflow.sweep import SegmentedSweep

    return SegmentedSweep(
        make_trainer_fn(spec),
        config,
        spec.grid,
        spec.num_seeds,
        spec.seed,
        spec.chunk_size,
        progress=progress,
        progress_interval=progress_interval,
    )


def auto_segment_updates(num_updates: int, segments: int = 20) -> int:
    return max(1, math.ceil(num_updates / segments))


def config_labels(grid: dict[str, tuple]) -> list[str]:
    import itertools

    from jaxrl.workflow.summary import format_value

    points = list(itertools.product(*grid.values()))
    return [
        ",".join(f"{n}={format_value(v)}" for n, v in zip(grid, p, strict=True)) or "all"
        for p in points
    ]


__all__ = [
    "auto_segment_updates",
    "base_config",
    "build_sweep",
    "compile_cache_dir",
    "config_labels",
    "make_env",
    "make_trainer_fn",
    "policy_maker",
    "setup_jax",
]
