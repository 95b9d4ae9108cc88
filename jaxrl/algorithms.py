"""Registry of every learner: ``get_algorithm(name) -> Algorithm``.

Each entry gives the learner's frozen config class and a ``make_train(config, env, env_params)
-> Trainer`` with one argument order for all (the tabular learners' own ``make_train`` takes
``(env, env_params, config)``; the registry adapts it). Modules are imported lazily.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
from collections.abc import Callable
from typing import Any

# name -> (module, config class, argument order of the module's make_train)
_ALGORITHMS: dict[str, tuple[str, str, str]] = {
    "tabular": ("jaxrl.tabular", "TabularConfig", "env_first"),
    "reinforce": ("jaxrl.agents.reinforce", "ReinforceConfig", "config_first"),
    "a2c": ("jaxrl.agents.a2c", "A2CConfig", "config_first"),
    "ppo": ("jaxrl.agents.ppo", "PPOConfig", "config_first"),
    "dqn": ("jaxrl.agents.dqn", "DQNConfig", "config_first"),
    "ddpg": ("jaxrl.agents.ddpg", "DDPGConfig", "config_first"),
    "td3": ("jaxrl.agents.td3", "TD3Config", "config_first"),
    "sac": ("jaxrl.agents.sac", "SACConfig", "config_first"),
    "pqn": ("jaxrl.agents.pqn", "PQNConfig", "config_first"),
}


@dataclasses.dataclass(frozen=True)
class Algorithm:
    name: str
    config_cls: type
    make_train: Callable[[Any, Any, Any], Any]  # (config, env, env_params) -> Trainer
    module: Any


def algorithm_names() -> list[str]:
    return list(_ALGORITHMS)


def _find_config(module: Any, preferred: str) -> type:
    if hasattr(module, preferred):
        return getattr(module, preferred)
    candidates = [
        v
        for k, v in vars(module).items()
        if k.endswith("Config") and dataclasses.is_dataclass(v) and v.__module__ == module.__name__
    ]
    if len(candidates) != 1:
        raise ImportError(f"{module.__name__} must define exactly one *Config dataclass")
    return candidates[0]


def get_algorithm(name: str) -> Algorithm:
    """Look up a learner by name; unknown names raise ``ValueError`` with suggestions."""
    if name not in _ALGORITHMS:
        close = difflib.get_close_matches(name, _ALGORITHMS, n=3)
        hint = f" Did you mean {', '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"Unknown algorithm {name!r}.{hint} Known: {', '.join(_ALGORITHMS)}")
    module_name, config_name, order = _ALGORITHMS[name]
    module = importlib.import_module(module_name)
    make = module.make_train
    if order == "env_first":

        def make_train(config, env, env_params, _make=make):
            return _make(env, env_params, config)

    else:
        make_train = make
    return Algorithm(name, _find_config(module, config_name), make_train, module)


__all__ = ["Algorithm", "algorithm_names", "get_algorithm"]
