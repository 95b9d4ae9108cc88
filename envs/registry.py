"""``envs.make(name) -> (env, params)`` for every named environment; ``envs.register`` adds one.

Built-in entries are lazy ``"module:attr"`` strings, so importing :mod:`envs` stays cheap and
the MuJoCo stack is only imported when an MJX env is asked for. A factory returns either an
:class:`envs.core.Environment` or a :class:`envs.tabular.TabularMDP` (wrapped in
:class:`envs.tabular.TabularEnv`). :func:`make` also takes a ``"module:attr"`` path itself
(``envs.make("mypkg.envs:make_env")``), which is how ``jaxrl train --env`` reaches a factory
that no registry names.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable
from typing import Any

from envs.core import Environment

_TABULAR = "envs.tabular"
_CLASSIC = "envs.classic_control"
_MJX = "envs.mjx"

Factory = Callable[..., Any]  # (**kwargs) -> Environment | TabularMDP

_REGISTRY: dict[str, str | Factory] = {
    # Tabular problems (envs/tabular): each returns a TabularMDP.
    "russell_norvig_4x3": f"{_TABULAR}:russell_norvig_4x3",
    "sutton_barto_4x4": f"{_TABULAR}:sutton_barto_4x4",
    "sutton_barto_5x5": f"{_TABULAR}:sutton_barto_5x5",
    "lecture_gridworld": f"{_TABULAR}:lecture_gridworld",
    "cliff_walking": f"{_TABULAR}:cliff_walking",
    "CliffWalking-v1": f"{_TABULAR}:cliff_walking",
    "windy_gridworld": f"{_TABULAR}:windy_gridworld",
    "frozen_lake": f"{_TABULAR}:frozen_lake",
    "FrozenLake-v1": f"{_TABULAR}:frozen_lake",
    "FrozenLake8x8-v1": f"{_TABULAR}:frozen_lake_8x8",
    "random_walk": f"{_TABULAR}:random_walk",
    "chain": f"{_TABULAR}:chain",
    "gamblers_problem": f"{_TABULAR}:gamblers_problem",
    "six_state_decision": f"{_TABULAR}:six_state_decision",
    "maximization_bias": f"{_TABULAR}:maximization_bias",
    "garnet": f"{_TABULAR}:garnet_from_seed",
    # Classic control (envs/classic_control), Gymnasium ids.
    "CartPole-v1": f"{_CLASSIC}:CartPole",
    "Acrobot-v1": f"{_CLASSIC}:Acrobot",
    "MountainCar-v0": f"{_CLASSIC}:MountainCar",
    "MountainCarContinuous-v0": f"{_CLASSIC}:MountainCarContinuous",
    "Pendulum-v1": f"{_CLASSIC}:Pendulum",
    # MJX locomotion (envs/mjx), brax's names.
    "ant": f"{_MJX}:Ant",
    "halfcheetah": f"{_MJX}:HalfCheetah",
    "hopper": f"{_MJX}:Hopper",
    "walker2d": f"{_MJX}:Walker2d",
    "humanoid": f"{_MJX}:Humanoid",
}


def register(name: str, factory: str | Factory) -> None:
    """Add an environment: ``make(name, **kwargs)`` calls ``factory(**kwargs)``, which returns
    an :class:`~envs.core.Environment` or a :class:`~envs.tabular.TabularMDP`. ``factory`` may
    be a lazy ``"module:attr"`` string (imported at the first ``make``). Registering a name
    again with the same factory does nothing; a name taken by another factory is a
    ``ValueError``."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(
            f"An environment's name must be a non-empty string without ':', got {name!r}"
        )
    if isinstance(factory, str):
        _split_path(factory)
    elif not callable(factory):
        raise ValueError(
            f"register({name!r}): factory must be callable or 'module:attr', got {factory!r}"
        )
    if _REGISTRY.get(name, factory) != factory:
        raise ValueError(f"An environment named {name!r} is already registered")
    _REGISTRY[name] = factory


def registered_names() -> list[str]:
    """All names accepted by :func:`make`."""
    return sorted(_REGISTRY)


def _split_path(path: str) -> tuple[str, str]:
    module, sep, attr = path.partition(":")
    if not (sep and module and attr):
        raise ValueError(f"An environment path is 'module:attr' (a factory), got {path!r}")
    return module, attr


def _from_path(path: str) -> Factory:
    module, attr = _split_path(path)
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"Environment {path!r}: cannot import it ({exc})") from None
    if not callable(factory):
        raise ValueError(f"Environment {path!r} is not callable (a factory is)")
    return factory


def _resolve(name: str) -> Factory:
    if name in _REGISTRY:
        entry = _REGISTRY[name]
        return _from_path(entry) if isinstance(entry, str) else entry
    if ":" in name:
        return _from_path(name)
    close = difflib.get_close_matches(name, _REGISTRY, n=3)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise ValueError(
        f"Unknown environment {name!r}.{hint} Known: {', '.join(registered_names())}, or a "
        "factory's 'module:attr' path (docs/envs.md, Add your own environment)"
    )


def make(name: str, **kwargs: Any) -> tuple[Environment, Any]:
    """Build a named environment (or the one a ``"module:attr"`` factory path builds):
    returns ``(env, env.default_params)``.

    ``kwargs`` go to the factory (e.g. ``make("frozen_lake", is_slippery=False)``);
    for tabular problems ``max_steps_in_episode`` sets the time limit of the
    :class:`~envs.tabular.TabularEnv`.
    """
    factory = _resolve(name)
    from envs.tabular.mdp import TabularMDP  # local: keeps the registry import-light

    max_steps = kwargs.pop("max_steps_in_episode", None)
    made = factory(**kwargs)
    if isinstance(made, TabularMDP):
        from envs.tabular.env import TabularEnv

        made = TabularEnv(made) if max_steps is None else TabularEnv(made, max_steps)
    elif max_steps is not None:
        raise ValueError(f"max_steps_in_episode is only accepted by tabular problems, not {name!r}")
    if not isinstance(made, Environment):
        raise ValueError(f"Factory for {name!r} returned {type(made).__name__}, not an Environment")
    return made, made.default_params


__all__ = ["make", "register", "registered_names"]
