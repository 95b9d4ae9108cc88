"""Pendulum-v1, a float32 port of Gymnasium's ``PendulumEnv``.

Swing a frictionless pendulum up and hold it: torque in ``[-2, 2]``, observation
``[cos th, sin th, th_dot]``, reward ``-(normalize(th)^2 + 0.1 th_dot^2 + 0.001 u^2)``, never
terminates, 200-step time limit reported as ``truncated``.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Box


@flax.struct.dataclass
class PendulumState:
    theta: jax.Array  # [] angle (rad, 0 = upright)
    theta_dot: jax.Array  # [] angular velocity
    last_u: jax.Array  # [] last applied (clipped) torque
    time: jax.Array  # [] int32 steps taken in this episode


@flax.struct.dataclass
class PendulumParams:
    max_speed: float = 8.0
    max_torque: float = 2.0
    dt: float = 0.05
    g: float = 10.0
    m: float = 1.0
    l: float = 1.0
    max_steps_in_episode: int = 200


def angle_normalize(x: jax.Array) -> jax.Array:
    """Wrap an angle to ``[-pi, pi)`` (Gymnasium's ``angle_normalize``)."""
    return ((x + jnp.pi) % (2 * jnp.pi)) - jnp.pi


class Pendulum(Environment[PendulumState, PendulumParams]):
    """Inverted pendulum swing-up with a continuous torque ``action: [1]``."""

    @property
    def name(self) -> str:
        return "Pendulum-v1"

    @property
    def default_params(self) -> PendulumParams:
        return PendulumParams()

    def reset(
        self, key: jax.Array, params: PendulumParams | None = None
    ) -> tuple[jax.Array, PendulumState]:
        high = jnp.array([jnp.pi, 1.0], jnp.float32)
        theta, theta_dot = jax.random.uniform(key, (2,), jnp.float32, -high, high)
        state = PendulumState(
            theta, theta_dot, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32)
        )
        return self.get_obs(state), state

    def step(
        self,
        key: jax.Array,
        state: PendulumState,
        action: jax.Array,
        params: PendulumParams | None = None,
    ) -> StepResult:
        p = self._params(params)
        u = jnp.clip(jnp.reshape(action, (-1,))[0], -p.max_torque, p.max_torque).astype(jnp.float32)
        th, thdot = state.theta, state.theta_dot
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * u**2
        new_thdot = thdot + (3 * p.g / (2 * p.l) * jnp.sin(th) + 3.0 / (p.m * p.l**2) * u) * p.dt
        new_thdot = jnp.clip(new_thdot, -p.max_speed, p.max_speed)
        new_th = th + new_thdot * p.dt
        new = PendulumState(new_th, new_thdot, u, state.time + 1)
        terminated = jnp.zeros((), bool)
        truncated = new.time >= p.max_steps_in_episode
        return self.get_obs(new), new, -costs, terminated, truncated, {}

    def get_obs(self, state: PendulumState) -> jax.Array:
        """``[cos th, sin th, th_dot]`` -> ``[3]`` float32."""
        return jnp.stack([jnp.cos(state.theta), jnp.sin(state.theta), state.theta_dot]).astype(
            jnp.float32
        )

    def observation_space(self, params: PendulumParams | None = None) -> Box:
        p = self._params(params)
        high = jnp.array([1.0, 1.0, p.max_speed], jnp.float32)
        return Box(-high, high, (3,), jnp.float32)

    def action_space(self, params: PendulumParams | None = None) -> Box:
        p = self._params(params)
        return Box(-p.max_torque, p.max_torque, (1,), jnp.float32)


__all__ = ["Pendulum", "PendulumParams", "PendulumState", "angle_normalize"]
