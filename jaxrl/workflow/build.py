"""A run's pieces from its :class:`~jaxrl.workflow.runs.RunSpec`: the environment, the learner's
config, its ``config -> Trainer`` (with the in-program evaluation of ``eval_every``) and the
segmented sweep. ``jaxrl train`` builds its run from these, and so do :func:`jaxrl.load_policy`
and ``jaxrl eval`` when they rebuild a run directory's programs."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import envs
from jaxrl.algorithms import Act, Algorithm, get_algorithm
from jaxrl.evaluate import with_evaluation
from jaxrl.training import Trainer
from jaxrl.workflow.coercion import config_from_dict
from jaxrl.workflow.spec import RunSpec
from jaxrl.workflow.summary import format_value
from jaxrl.workflow.sweep import SegmentedSweep

# The step limit of one in-program evaluation episode (:func:`trainer_maker`), on top of
# the env's own time limit.
EVAL_MAX_STEPS = 1000


def make_env(name: str, kwargs: dict[str, Any]) -> tuple[Any, Any]:
    """``envs.make(name, **kwargs)``; keyword arguments the factory refuses are a
    ``ValueError`` naming the environment."""
    try:
        return envs.make(name, **kwargs)
    except TypeError as exc:
        raise ValueError(
            f"Environment {name!r} does not take these keyword arguments: {exc}"
        ) from None


def policy_maker(algo: Algorithm) -> Callable[[Any, Any, Any], Act]:
    """The learner's ``make_policy``; a ``ValueError`` when it has none (evaluation needs it)."""
    if algo.make_policy is None:
        raise ValueError(
            f"--algo {algo.name} has no make_policy(config, env, env_params), which evaluation "
            "needs"
        )
    return algo.make_policy


def trainer_maker(spec: RunSpec) -> Callable[[Any], Trainer]:
    """``config -> Trainer`` of the spec's learner on its environment, with the greedy-policy
    evaluation of ``spec.eval_every`` wrapped around it (:func:`jaxrl.evaluate.with_evaluation`)."""
    algo = get_algorithm(spec.algo)
    env, env_params = make_env(spec.env, spec.env_kwargs)
    if not spec.eval_every:
        return lambda cfg: algo.make_train(cfg, env, env_params)
    make_policy = policy_maker(algo)

    def make(cfg):
        trainer = algo.make_train(cfg, env, env_params)
        act = make_policy(cfg, env, env_params)
        return with_evaluation(
            trainer, act, env, env_params, spec.eval_every, spec.eval_episodes, EVAL_MAX_STEPS
        )

    return make


def base_config(spec: RunSpec) -> Any:
    """The learner's config as ``config.yaml`` stores it (``spec.config``)."""
    return config_from_dict(get_algorithm(spec.algo).config_cls, spec.config, "config.yaml")


def build_sweep(
    spec: RunSpec, config: Any, progress: Any = None, progress_interval: int = 0
) -> SegmentedSweep:
    """The spec's :class:`SegmentedSweep` around ``config`` (nothing is compiled yet)."""
    return SegmentedSweep(
        trainer_maker(spec),
        config,
        spec.grid,
        spec.num_seeds,
        spec.seed,
        spec.chunk_size,
        progress=progress,
        progress_interval=progress_interval,
    )


def auto_segment_updates(num_updates: int, segments: int = 20) -> int:
    """Updates per segment when none are given: about ``segments`` segments per chunk, the
    length a divisor of ``num_updates`` where one lies within 2x of ``ceil(num_updates /
    segments)``, so that no shorter last segment needs a program of its own."""
    k = max(1, math.ceil(num_updates / segments))
    return next((d for d in range(k, min(2 * k, num_updates) + 1) if num_updates % d == 0), k)


def config_labels(grid: dict[str, tuple]) -> list[str]:
    """``"lr=0.001,gamma=0.99"`` per grid point (``"all"`` without a grid)."""
    points = list(itertools.product(*grid.values()))
    return [
        ",".join(f"{n}={format_value(v)}" for n, v in zip(grid, p, strict=True)) or "all"
        for p in points
    ]


__all__ = [
    "EVAL_MAX_STEPS",
    "auto_segment_updates",
    "base_config",
    "build_sweep",
    "config_labels",
    "make_env",
    "trainer_maker",
    "policy_maker",
]
