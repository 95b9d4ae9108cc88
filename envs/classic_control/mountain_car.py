"""MountainCar-v0 and MountainCarContinuous-v0 (Moore 1990), float32 ports of Gymnasium's
``MountainCarEnv`` and ``Continuous_MountainCarEnv``.

An under-powered car in a valley (height ``sin(3 x)``) must rock back and forth to reach the
flag. Velocity and position are clipped; hitting the left wall stops the car. Discrete:
actions ``{0: left, 1: none, 2: right}``, reward ``-1`` per step, goal ``x >= 0.5``, 200-step
limit. Continuous: force ``a in [-1, 1]``, reward ``100`` at the goal ``x >= 0.45`` minus
``0.1 a^2`` (of the *unclipped* action, as in Gymnasium), 999-step limit. Time limits are
reported as ``truncated``.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Box, Discrete


@flax.struct.dataclass
class MountainCarState:
    position: jax.Array  # [] x
    velocity: jax.Array  # [] dx/dt per step
    time: jax.Array  # [] int32 steps taken in this episode


@flax.struct.dataclass
class MountainCarParams:
    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.5
    goal_velocity: float = 0.0
    force: float = 0.001
    gravity: float = 0.0025
    max_steps_in_episode: int = 200


@flax.struct.dataclass
class MountainCarContinuousParams:
    min_action: float = -1.0
    max_action: float = 1.0
    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.45
    goal_velocity: float = 0.0
    power: float = 0.0015
    gravity: float = 0.0025
    max_steps_in_episode: int = 999


def _reset(key: jax.Array) -> MountainCarState:
    position = jax.random.uniform(key, (), jnp.float32, -0.6, -0.4)
    return MountainCarState(position, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))


def _position_velocity(state: MountainCarState) -> jax.Array:
    """``[2]`` float32: ``(position, velocity)``, the observation of both variants."""
    return jnp.stack([state.position, state.velocity]).astype(jnp.float32)


def _move(
    p: MountainCarParams | MountainCarContinuousParams, state: MountainCarState, accel: jax.Array
) -> tuple[MountainCarState, jax.Array]:
    """Shared kinematics: returns the next state and ``terminated``."""
    velocity = jnp.clip(state.velocity + accel, -p.max_speed, p.max_speed)
    position = jnp.clip(state.position + velocity, p.min_position, p.max_position)
    velocity = jnp.where((position == p.min_position) & (velocity < 0), 0.0, velocity)
    terminated = (position >= p.goal_position) & (velocity >= p.goal_velocity)
    return MountainCarState(position, velocity, state.time + 1), terminated


def _state_space(p: MountainCarParams | MountainCarContinuousParams) -> Box:
    low = jnp.array([p.min_position, -p.max_speed], jnp.float32)
    high = jnp.array([p.max_position, p.max_speed], jnp.float32)
    return Box(low, high, (2,), jnp.float32)


class MountainCar(Environment[MountainCarState, MountainCarParams]):
    """Discrete mountain car: push left (0), nothing (1) or right (2)."""

    @property
    def name(self) -> str:
        return "MountainCar-v0"

    @property
    def default_params(self) -> MountainCarParams:
        return MountainCarParams()

    def reset(
        self, key: jax.Array, params: MountainCarParams | None = None
    ) -> tuple[jax.Array, MountainCarState]:
        state = _reset(key)
        return self.get_obs(state), state

    def step(
        self,
        key: jax.Array,
        state: MountainCarState,
        action: jax.Array,
        params: MountainCarParams | None = None,
    ) -> StepResult:
        p = self._params(params)
        accel = (action - 1) * p.force + jnp.cos(3 * state.position) * (-p.gravity)
        new, terminated = _move(p, state, accel)
        truncated = (new.time >= p.max_steps_in_episode) & ~terminated
        reward = -jnp.ones((), jnp.float32)
        return self.get_obs(new), new, reward, terminated, truncated, {}

    def get_obs(self, state: MountainCarState) -> jax.Array:
        return _position_velocity(state)

    def observation_space(self, params: MountainCarParams | None = None) -> Box:
        return _state_space(self._params(params))

    def action_space(self, params: MountainCarParams | None = None) -> Discrete:
        return Discrete(3)


class MountainCarContinuous(Environment[MountainCarState, MountainCarContinuousParams]):
    """Continuous mountain car: ``action: [1]`` force in ``[-1, 1]``."""

    @property
    def name(self) -> str:
        return "MountainCarContinuous-v0"

    @property
    def default_params(self) -> MountainCarContinuousParams:
        return MountainCarContinuousParams()

    def reset(
        self, key: jax.Array, params: MountainCarContinuousParams | None = None
    ) -> tuple[jax.Array, MountainCarState]:
        state = _reset(key)
        return self.get_obs(state), state

    def step(
        self,
        key: jax.Array,
        state: MountainCarState,
        action: jax.Array,
        params: MountainCarContinuousParams | None = None,
    ) -> StepResult:
        p = self._params(params)
        a = jnp.reshape(action, (-1,))[0].astype(jnp.float32)
        force = jnp.clip(a, p.min_action, p.max_action)
        accel = force * p.power - p.gravity * jnp.cos(3 * state.position)
        new, terminated = _move(p, state, accel)
        truncated = (new.time >= p.max_steps_in_episode) & ~terminated
        reward = jnp.where(terminated, 100.0, 0.0) - 0.1 * a**2
        return self.get_obs(new), new, reward.astype(jnp.float32), terminated, truncated, {}

    def get_obs(self, state: MountainCarState) -> jax.Array:
        return _position_velocity(state)

    def observation_space(self, params: MountainCarContinuousParams | None = None) -> Box:
        return _state_space(self._params(params))

    def action_space(self, params: MountainCarContinuousParams | None = None) -> Box:
        p = self._params(params)
        return Box(p.min_action, p.max_action, (1,), jnp.float32)


__all__ = [
    "MountainCar",
    "MountainCarContinuous",
    "MountainCarContinuousParams",
    "MountainCarParams",
    "MountainCarState",
]
