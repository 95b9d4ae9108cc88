"""Acrobot-v1 (Sutton 1996; "book" dynamics of Sutton & Barto 2018), a float32 port
of Gymnasium's ``AcrobotEnv``.

Two-link pendulum actuated at the joint between the links; torque in ``{-1, 0, +1}``. One step
integrates the equations of motion over ``dt = 0.2`` s with a single classical RK4 step (as
Gymnasium's ``rk4`` with ``t = [0, dt]``), wraps the angles to ``[-pi, pi]`` and bounds the
velocities. Reward ``-1`` per step and ``0`` on the terminating step (free end above the bar:
``-cos(th1) - cos(th1 + th2) > 1``); 500-step time limit reported as ``truncated``.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Box, Discrete


@flax.struct.dataclass
class AcrobotState:
    theta1: jax.Array  # [] angle of the first link (0 = hanging down)
    theta2: jax.Array  # [] angle of the second link relative to the first
    dtheta1: jax.Array  # [] angular velocity of link 1
    dtheta2: jax.Array  # [] angular velocity of link 2
    time: jax.Array  # [] int32 steps taken in this episode


@flax.struct.dataclass
class AcrobotParams:
    dt: float = 0.2
    link_length_1: float = 1.0
    link_length_2: float = 1.0  # only used for rendering in Gymnasium
    link_mass_1: float = 1.0
    link_mass_2: float = 1.0
    link_com_pos_1: float = 0.5
    link_com_pos_2: float = 0.5
    link_moi: float = 1.0  # moment of inertia of both links
    max_vel_1: float = 4 * jnp.pi
    max_vel_2: float = 9 * jnp.pi
    gravity: float = 9.8
    torque_noise_max: float = 0.0
    max_steps_in_episode: int = 500


AVAIL_TORQUE = (-1.0, 0.0, 1.0)


def wrap(x: jax.Array, low: float, high: float) -> jax.Array:
    """Gymnasium's ``wrap``: shift ``x`` by whole periods ``high - low`` into ``[low, high]``."""
    diff = high - low
    x = x - diff * jnp.maximum(jnp.ceil((x - high) / diff), 0.0)
    return x + diff * jnp.maximum(jnp.ceil((low - x) / diff), 0.0)


def dsdt(params: AcrobotParams, s: jax.Array, torque: jax.Array) -> jax.Array:
    """Time derivative of ``s = [th1, th2, dth1, dth2]`` ("book" dynamics) -> ``[4]``."""
    p = params
    m1, m2, l1 = p.link_mass_1, p.link_mass_2, p.link_length_1
    lc1, lc2, i1, i2, g = p.link_com_pos_1, p.link_com_pos_2, p.link_moi, p.link_moi, p.gravity
    theta1, theta2, dtheta1, dtheta2 = s
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * jnp.cos(theta2)) + i1 + i2
    d2 = m2 * (lc2**2 + l1 * lc2 * jnp.cos(theta2)) + i2
    phi2 = m2 * lc2 * g * jnp.cos(theta1 + theta2 - jnp.pi / 2.0)
    phi1 = (
        -m2 * l1 * lc2 * dtheta2**2 * jnp.sin(theta2)
        - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * jnp.sin(theta2)
        + (m1 * lc1 + m2 * l1) * g * jnp.cos(theta1 - jnp.pi / 2)
        + phi2
    )
    ddtheta2 = (torque + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * jnp.sin(theta2) - phi2) / (
        m2 * lc2**2 + i2 - d2**2 / d1
    )
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    return jnp.stack([dtheta1, dtheta2, ddtheta1, ddtheta2])


def rk4_step(params: AcrobotParams, s: jax.Array, torque: jax.Array) -> jax.Array:
    """One classical Runge-Kutta step of length ``params.dt`` (Gymnasium's ``rk4``)."""
    dt = params.dt
    dt2 = dt / 2.0
    k1 = dsdt(params, s, torque)
    k2 = dsdt(params, s + dt2 * k1, torque)
    k3 = dsdt(params, s + dt2 * k2, torque)
    k4 = dsdt(params, s + dt * k3, torque)
    return s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


class Acrobot(Environment[AcrobotState, AcrobotParams]):
    """Swing the tip of a two-link underactuated pendulum above the bar (``action`` in 0..2)."""

    @property
    def name(self) -> str:
        return "Acrobot-v1"

    @property
    def default_params(self) -> AcrobotParams:
        return AcrobotParams()

    def reset(
        self, key: jax.Array, params: AcrobotParams | None = None
    ) -> tuple[jax.Array, AcrobotState]:
        th1, th2, dth1, dth2 = jax.random.uniform(key, (4,), jnp.float32, -0.1, 0.1)
        state = AcrobotState(th1, th2, dth1, dth2, jnp.zeros((), jnp.int32))
        return self.get_obs(state), state

    def step(
        self,
        key: jax.Array,
        state: AcrobotState,
        action: jax.Array,
        params: AcrobotParams | None = None,
    ) -> StepResult:
        p = self._params(params)
        torque = jnp.asarray(AVAIL_TORQUE, jnp.float32)[action]
        noise = jax.random.uniform(key, (), jnp.float32, -1.0, 1.0) * p.torque_noise_max
        torque = torque + noise
        s = jnp.stack([state.theta1, state.theta2, state.dtheta1, state.dtheta2])
        ns = rk4_step(p, s, torque)
        new = AcrobotState(
            theta1=wrap(ns[0], -jnp.pi, jnp.pi),
            theta2=wrap(ns[1], -jnp.pi, jnp.pi),
            dtheta1=jnp.clip(ns[2], -p.max_vel_1, p.max_vel_1),
            dtheta2=jnp.clip(ns[3], -p.max_vel_2, p.max_vel_2),
            time=state.time + 1,
        )
        terminated = -jnp.cos(new.theta1) - jnp.cos(new.theta2 + new.theta1) > 1.0
        truncated = (new.time >= p.max_steps_in_episode) & ~terminated
        reward = jnp.where(terminated, 0.0, -1.0).astype(jnp.float32)
        return self.get_obs(new), new, reward, terminated, truncated, {}

    def get_obs(self, state: AcrobotState) -> jax.Array:
        """``[cos th1, sin th1, cos th2, sin th2, dth1, dth2]`` -> ``[6]`` float32."""
        return jnp.stack(
            [
                jnp.cos(state.theta1),
                jnp.sin(state.theta1),
                jnp.cos(state.theta2),
                jnp.sin(state.theta2),
                state.dtheta1,
                state.dtheta2,
            ]
        ).astype(jnp.float32)

    def observation_space(self, params: AcrobotParams | None = None) -> Box:
        p = self._params(params)
        high = jnp.array([1.0, 1.0, 1.0, 1.0, p.max_vel_1, p.max_vel_2], jnp.float32)
        return Box(-high, high, (6,), jnp.float32)

    def action_space(self, params: AcrobotParams | None = None) -> Discrete:
        return Discrete(3)


__all__ = ["Acrobot", "AcrobotParams", "AcrobotState", "dsdt", "rk4_step", "wrap"]
