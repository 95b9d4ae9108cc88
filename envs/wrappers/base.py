"""The base :class:`Wrapper` every wrapper of :mod:`envs.wrappers` derives from.

A wrapper is an :class:`~envs.core.Environment` around another one: it passes the *base* env's
``params`` through unchanged and keeps its own state record around the inner state
(``state.env_state``). :func:`map_final_obs` lets observation wrappers transform the
``info["final_obs"]`` an inner :class:`~envs.wrappers.AutoReset` put there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax

from envs.core import Environment, StepResult
from envs.spaces import Space


class Wrapper(Environment):
    """Base wrapper: delegates everything to ``self.env``."""

    def __init__(self, env: Environment):
        if not isinstance(env, Environment):
            raise ValueError(
                f"{type(self).__name__} wraps an Environment, got {type(env).__name__}"
            )
        self.env = env

    @property
    def default_params(self) -> Any:
        return self.env.default_params

    @property
    def name(self) -> str:
        return self.env.name

    @property
    def unwrapped(self) -> Environment:
        """The innermost (base) environment."""
        return self.env.unwrapped if isinstance(self.env, Wrapper) else self.env

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, Any]:
        return self.env.reset(key, params)

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        return self.env.step(key, state, action, params)

    def observation_space(self, params: Any = None) -> Space:
        return self.env.observation_space(params)

    def action_space(self, params: Any = None) -> Space:
        return self.env.action_space(params)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.env!r})"


def map_final_obs(info: dict[str, Any], fn: Callable[[jax.Array], jax.Array]) -> dict[str, Any]:
    """``info`` with ``fn`` applied to ``info["final_obs"]`` (unchanged when absent)."""
    return {**info, "final_obs": fn(info["final_obs"])} if "final_obs" in info else info


__all__ = ["Wrapper", "map_final_obs"]
