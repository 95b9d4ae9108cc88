"""Registry of every learner: ``get_algorithm(name) -> Algorithm``.

Each entry gives the learner's frozen config class and its two constructors, with one
argument order for all:

* ``make_train(config, env, env_params) -> Trainer`` (:mod:`jaxrl.training`);
* ``make_policy(config, env, env_params) -> act``, ``act(carry_or_params, obs, key=None) ->
  action``: greedy when ``key`` is None, the learner's exploring policy otherwise;
  ``carry_or_params`` is a training carry or ``trainer.params(carry)``.

Modules are imported lazily (on ``get_algorithm``).
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
from collections.abc import Callable
from typing import Any

# name -> (module, config class); the module defines make_train and make_policy.
_ALGORITHMS: dict[str, tuple[str, ...]] = {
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


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """One registered learner."""

    name: str
    config_cls: type
    make_train: Callable[[Any, Any, Any], Any]  # (config, env, env_params) -> Trainer
    module: Any
    make_policy: Callable[[Any, Any, Any], Act] | None = None  # (config, env, env_params) -> act


def algorithm_names() -> list[str]:
    """The registered learners' names."""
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
    module_name, config_name = _ALGORITHMS[name][:2]
    module = importlib.import_module(module_name)
    return Algorithm(
        name=name,
        config_cls=_find_config(module, config_name),
        make_train=module.make_train,
        module=module,
        make_policy=module.make_policy,
    )


__all__ = ["Act", "Algorithm", "algorithm_names", "get_algorithm"]
