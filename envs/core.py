"""The common environment protocol (gymnax 1.0 signature).

Every environment in ``envs`` is a stateless object whose methods are pure functions::

    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

``EnvState`` and ``EnvParams`` are separate pytrees (``flax.struct.dataclass``), so physics
constants and settings in ``EnvParams`` can be vmapped. ``terminated`` marks a true terminal
state (no bootstrapping); ``truncated`` marks a time limit (learners bootstrap through it).
Base environments do **not** auto-reset: wrap them with :class:`envs.wrappers.AutoReset`.

``info`` is always a dict with a fixed structure for a given env (so it can be carried
through ``lax.scan`` / ``lax.cond``).
"""

from __future__ import annotations

import abc
from typing import Any, Generic, TypeVar

import jax

from envs.spaces import Space

TEnvState = TypeVar("TEnvState")
TEnvParams = TypeVar("TEnvParams")

StepResult = tuple[jax.Array, Any, jax.Array, jax.Array, jax.Array, dict[str, Any]]


class Environment(abc.ABC, Generic[TEnvState, TEnvParams]):
    """Base class of every environment: pure ``reset`` / ``step`` plus spaces."""

    @property
    @abc.abstractmethod
    def default_params(self) -> TEnvParams:
        """The default ``EnvParams`` pytree."""

    @abc.abstractmethod
    def reset(
        self, key: jax.Array, params: TEnvParams | None = None
    ) -> tuple[jax.Array, TEnvState]:
        """Sample an initial state: returns ``(obs, state)``."""

    @abc.abstractmethod
    def step(
        self,
        key: jax.Array,
        state: TEnvState,
        action: jax.Array,
        params: TEnvParams | None = None,
    ) -> StepResult:
        """One transition: ``(obs, state, reward, terminated, truncated, info)``."""

    @abc.abstractmethod
    def observation_space(self, params: TEnvParams | None = None) -> Space:
        """Space of observations."""

    @abc.abstractmethod
    def action_space(self, params: TEnvParams | None = None) -> Space:
        """Space of actions."""

    @property
    def name(self) -> str:
        return type(self).__name__

    def _params(self, params: TEnvParams | None) -> TEnvParams:
        return self.default_params if params is None else params


__all__ = ["Environment", "StepResult"]
