"""CartPole-v1 (Barto, Sutton & Anderson 1983), a float32 port of Gymnasium's ``CartPoleEnv``.

Same constants, explicit-Euler integration, +1 reward per step (including the terminating
step), termination when ``|x| > 2.4`` or ``|theta| > 12 deg`` and a 500-step time limit,
reported as ``truncated``.
"""

from __future__ import annotations

import math

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Box, Discrete


@flax.struct.dataclass
class CartPoleState:
    x: jax.Array  # [] cart position
    x_dot: jax.Array  # [] cart velocity
    theta: jax.Array  # [] pole angle (rad, 0 = upright)
    theta_dot: jax.Array  # [] pole angular velocity
    time: jax.Array  # [] int32 steps taken in this episode


@flax.struct.dataclass
class CartPoleParams:
    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5  # half the pole's length
    force_mag: float = 10.0
    tau: float = 0.02  # seconds between state updates
    theta_threshold_radians: float = 12 * 2 * math.pi / 360
    x_threshold: float = 2.4
    max_steps_in_episode: int = 500


class CartPole(Environment[CartPoleState, CartPoleParams]):
    """Push a cart left (action 0) or right (action 1) to keep the pole upright."""

    @property
    def name(self) -> str:
        return "CartPole-v1"

    @property
    def default_params(self) -> CartPoleParams:
        return CartPoleParams()

    def reset(
        self, key: jax.Array, params: CartPoleParams | None = None
    ) -> tuple[jax.Array, CartPoleState]:
        x, x_dot, theta, theta_dot = jax.random.uniform(key, (4,), jnp.float32, -0.05, 0.05)
        state = CartPoleState(x, x_dot, theta, theta_dot, jnp.zeros((), jnp.int32))
        return self.get_obs(state), state

    def step(
        self,
        key: jax.Array,
        state: CartPoleState,
        action: jax.Array,
        params: CartPoleParams | None = None,
    ) -> StepResult:
        p = self._params(params)
        total_mass = p.masspole + p.masscart
        polemass_length = p.masspole * p.length
        force = jnp.where(action == 1, p.force_mag, -p.force_mag)
        costheta, sintheta = jnp.cos(state.theta), jnp.sin(state.theta)
        temp = (force + polemass_length * state.theta_dot**2 * sintheta) / total_mass
        thetaacc = (p.gravity * sintheta - costheta * temp) / (
            p.length * (4.0 / 3.0 - p.masspole * costheta**2 / total_mass)
        )
        xacc = temp - polemass_length * thetaacc * costheta / total_mass
        new = CartPoleState(
            x=state.x + p.tau * state.x_dot,
            x_dot=state.x_dot + p.tau * xacc,
            theta=state.theta + p.tau * state.theta_dot,
            theta_dot=state.theta_dot + p.tau * thetaacc,
            time=state.time + 1,
        )
        terminated = (jnp.abs(new.x) > p.x_threshold) | (
            jnp.abs(new.theta) > p.theta_threshold_radians
        )
        truncated = (new.time >= p.max_steps_in_episode) & ~terminated
        reward = jnp.ones((), jnp.float32)
        return self.get_obs(new), new, reward, terminated, truncated, {}

    def get_obs(self, state: CartPoleState) -> jax.Array:
        """``[x, x_dot, theta, theta_dot]`` -> ``[4]`` float32."""
        return jnp.stack([state.x, state.x_dot, state.theta, state.theta_dot]).astype(jnp.float32)

    def observation_space(self, params: CartPoleParams | None = None) -> Box:
        p = self._params(params)
        high = jnp.array(
            [p.x_threshold * 2, jnp.inf, p.theta_threshold_radians * 2, jnp.inf], jnp.float32
        )
        return Box(-high, high, (4,), jnp.float32)

    def action_space(self, params: CartPoleParams | None = None) -> Discrete:
        return Discrete(2)


__all__ = ["CartPole", "CartPoleParams", "CartPoleState"]
