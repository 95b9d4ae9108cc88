"""Registry of every learner: ``get_algorithm(name) -> Algorithm``, ``register(...)`` to add one.

Each entry gives the learner's frozen config class and its two constructors, with one
argument order for all:

* ``make_train(config, env, env_params) -> Trainer`` (:mod:`jaxrl.training`);
* ``make_policy(config, env, env_params) -> act``, ``act(carry_or_params, obs, key=None) ->
  action``: greedy when ``key`` is None, the learner's exploring policy otherwise;
  ``carry_or_params`` is a training carry or ``trainer.params(carry)``.

A learner is found by its registered name (the built-in ones, then those added with
:func:`register`) or by the import path of a *learner module*: a module that defines exactly
one ``*Config`` dataclass, ``make_train`` and (for evaluation) ``make_policy``, such as
``jaxrl train --algo mypkg.my_learner``. The built-in modules are imported on first use.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import inspect
import sys
from collections.abc import Callable
from types import ModuleType
from typing import Any

# The built-in learners: name -> (module, config class); the module defines make_train and
# make_policy.
_BUILTIN: dict[str, tuple[str, str]] = {
    "tabular": ("jaxrl.tabular", "TabularConfig"),
    "reinforce": ("jaxrl.agents.reinforce", "ReinforceConfig"),
    "a2c": ("jaxrl.agents.a2c", "A2CConfig"),
    "ppo": ("jaxrl.agents.ppo", "PPOConfig"),
    "dqn": ("jaxrl.agents.dqn", "DQNConfig"),
    "ddpg": ("jaxrl.agents.ddpg", "DDPGConfig"),
    "td3": ("jaxrl.agents.td3", "TD3Config"),
    "sac": ("jaxrl.agents.sac", "SACConfig"),
    "pqn": ("jaxrl.agents.pqn", "PQNConfig"),
}

Act = Callable[..., Any]  # act(carry_or_params, obs, key=None) -> action


def acting_params(
    carry_or_params: Any,
    carry_type: type | tuple[type, ...],
    params: Callable[[Any], Any],
    carry_required: str | None = None,
) -> Any:
    """The parameters an ``act`` acts with, from either argument it accepts:
    ``params(carry_or_params)`` for a training carry (an instance of ``carry_type``), else the
    argument itself (bare ``trainer.params(carry)``). ``carry_required``: why the learner
    needs the carry (say, the running observation statistics live in it); bare params then
    raise a ``ValueError`` giving that reason."""
    if isinstance(carry_or_params, carry_type):
        return params(carry_or_params)
    if carry_required is not None:
        raise ValueError(f"{carry_required}: pass the training carry, not bare params")
    return carry_or_params


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """One learner."""

    name: str
    config_cls: type
    make_train: Callable[[Any, Any, Any], Any]  # (config, env, env_params) -> Trainer
    module: ModuleType | None  # where make_train is defined (its docstring: `jaxrl list`)
    make_policy: Callable[[Any, Any, Any], Act] | None = None  # (config, env, env_params) -> act


_REGISTERED: dict[str, Algorithm] = {}


def register(
    name: str,
    config_cls: type,
    make_train: Callable[[Any, Any, Any], Any],
    make_policy: Callable[[Any, Any, Any], Act] | None = None,
) -> Algorithm:
    """Add a learner under ``name``: ``get_algorithm(name)``, ``jaxrl train --algo name`` in
    this process. ``config_cls`` is a frozen dataclass (its fields become the command line's
    flags); ``make_policy`` is needed by evaluation (``--eval-every``, ``jaxrl eval``,
    :func:`jaxrl.load_policy`). Registering a name again with the same learner does nothing;
    a built-in name or a name taken by another learner is a ``ValueError``."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"A learner's name must be a non-empty string without ':', got {name!r}")
    if not (isinstance(config_cls, type) and dataclasses.is_dataclass(config_cls)):
        raise ValueError(f"register({name!r}): config_cls must be a dataclass, got {config_cls!r}")
    if not callable(make_train):
        raise ValueError(f"register({name!r}): make_train must be callable, got {make_train!r}")
    if make_policy is not None and not callable(make_policy):
        raise ValueError(f"register({name!r}): make_policy must be callable, got {make_policy!r}")
    module = sys.modules.get(getattr(make_train, "__module__", None) or "")
    algo = Algorithm(name, config_cls, make_train, module, make_policy)
    if name in _BUILTIN or _REGISTERED.get(name, algo) != algo:
        raise ValueError(f"A learner named {name!r} is already registered")
    _REGISTERED[name] = algo
    return algo


def algorithm_names() -> list[str]:
    """The registered learners' names (the built-in ones first)."""
    return [*_BUILTIN, *_REGISTERED]


def from_module(module: ModuleType, name: str | None = None) -> Algorithm:
    """The learner a module defines: its one ``*Config`` dataclass (or the class named
    ``name``), ``make_train`` and ``make_policy`` (optional)."""
    label = name or module.__name__
    configs = [
        v
        for k, v in vars(module).items()
        if k.endswith("Config") and inspect.isclass(v) and dataclasses.is_dataclass(v)
        if v.__module__ == module.__name__
    ]
    make_train = getattr(module, "make_train", None)
    if len(configs) != 1 or not callable(make_train):
        raise ValueError(
            f"--algo {label!r}: a learner module needs exactly one *Config dataclass and "
            f"make_train(config, env, env_params) (found {len(configs)} config classes"
            f"{'' if callable(make_train) else ', no make_train'})"
        )
    return Algorithm(label, configs[0], make_train, module, getattr(module, "make_policy", None))


def get_algorithm(name: str) -> Algorithm:
    """A learner by registered name or by the import path of a learner module; anything
    else raises ``ValueError`` naming the known learners (with close matches)."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name in _BUILTIN:
        module_name, config_name = _BUILTIN[name]
        module = importlib.import_module(module_name)
        return Algorithm(
            name, getattr(module, config_name), module.make_train, module, module.make_policy
        )
    if all(part.isidentifier() for part in name.split(".")):
        try:
            return from_module(importlib.import_module(name))
        except ModuleNotFoundError as exc:
            if "." in name or exc.name != name:  # (a module there that fails to import)
                raise ValueError(f"--algo {name!r}: cannot import it ({exc})") from None
        except ImportError as exc:
            raise ValueError(f"--algo {name!r}: cannot import it ({exc})") from None
    known = algorithm_names()
    close = difflib.get_close_matches(name, known, n=3)
    hint = f" Did you mean {', '.join(map(repr, close))}?" if close else ""
    raise ValueError(
        f"Unknown algorithm {name!r}.{hint} Known: {', '.join(known)}, or the import path of "
        "a learner module (docs/agents.md, Add your own learner)"
    )


__all__ = [
    "Act",
    "Algorithm",
    "acting_params",
    "algorithm_names",
    "from_module",
    "get_algorithm",
    "register",
]
