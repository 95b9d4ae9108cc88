"""Observation transforms: running normalisation and partial observability (POMDPs).

:class:`NormalizeObservation` keeps running statistics that must survive episodes, so it goes
*outside* :class:`~envs.wrappers.AutoReset`; :class:`PartialObservation` is per-episode and may
go inside. Both also transform ``info["final_obs"]``, so it stays in the space of ``obs``.
The observation functions (:data:`ObsFn`) act on one observation ``[*obs_shape]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Box, Space
from envs.wrappers.base import Wrapper, map_final_obs

ObsFn = Callable[[jax.Array, jax.Array], jax.Array]  # (key, obs) -> obs


@flax.struct.dataclass
class NormalizeObservationState:
    env_state: Any
    mean: jax.Array  # [*obs_shape] running mean
    var: jax.Array  # [*obs_shape] running (population) variance
    count: jax.Array  # [] float32 samples seen (starts at 1e-4, as in Gymnasium)


class NormalizeObservation(Wrapper):
    """Normalise observations with running mean / variance carried in the wrapper's state.

    Gymnasium's ``NormalizeObservation`` semantics: every observation (from ``reset`` and
    ``step``) is first folded into the statistics (Chan et al. parallel update, ``count``
    starting at ``1e-4``), then returned as ``(obs - mean) / sqrt(var + 1e-8)``. Outside
    :class:`VecEnv` the statistics are shared by the whole batch (one update per batch), inside
    it each env has its own. Place it outside :class:`AutoReset` (an auto-reset would restart
    the statistics otherwise). ``info["final_obs"]`` is normalised with the same statistics.
    With ``update=False`` the statistics are frozen.
    """

    def __init__(self, env: Environment, update: bool = True, epsilon: float = 1e-8):
        super().__init__(env)
        self.update = update
        self.epsilon = epsilon

    def _obs_shape(self, params: Any) -> tuple[int, ...]:
        return tuple(self.env.observation_space(params).shape)

    def _fold(self, state: NormalizeObservationState, obs: jax.Array) -> NormalizeObservationState:
        if not self.update:
            return state
        batch = obs.reshape((-1,) + state.mean.shape).astype(jnp.float32)
        b_mean, b_var = jnp.mean(batch, axis=0), jnp.var(batch, axis=0)
        b_count = jnp.asarray(batch.shape[0], jnp.float32)
        total = state.count + b_count
        delta = b_mean - state.mean
        mean = state.mean + delta * b_count / total
        m2 = state.var * state.count + b_var * b_count + delta**2 * state.count * b_count / total
        return state.replace(mean=mean, var=m2 / total, count=total)

    def _normalize(self, state: NormalizeObservationState, obs: jax.Array) -> jax.Array:
        return ((obs - state.mean) / jnp.sqrt(state.var + self.epsilon)).astype(jnp.float32)

    def reset(
        self, key: jax.Array, params: Any = None
    ) -> tuple[jax.Array, NormalizeObservationState]:
        obs, env_state = self.env.reset(key, params)
        shape = self._obs_shape(params)
        state = NormalizeObservationState(
            env_state,
            jnp.zeros(shape, jnp.float32),
            jnp.ones(shape, jnp.float32),
            jnp.asarray(1e-4, jnp.float32),
        )
        state = self._fold(state, obs)
        return self._normalize(state, obs), state

    def step(
        self,
        key: jax.Array,
        state: NormalizeObservationState,
        action: jax.Array,
        params: Any = None,
    ) -> StepResult:
        obs, env_state, reward, terminated, truncated, info = self.env.step(
            key, state.env_state, action, params
        )
        state = self._fold(state.replace(env_state=env_state), obs)
        info = map_final_obs(info, lambda o: self._normalize(state, o))
        return self._normalize(state, obs), state, reward, terminated, truncated, info

    def observation_space(self, params: Any = None) -> Box:
        shape = self._obs_shape(params)
        return Box(-jnp.inf, jnp.inf, shape, jnp.float32)


@flax.struct.dataclass
class PartialObservationState:
    env_state: Any


class PartialObservation(Wrapper):
    """Turn an MDP into a POMDP: observe ``obs_fn(key, obs)`` instead of ``obs``.

    ``obs_fn(key, obs) -> obs`` acts on ONE observation (``[*obs_shape]``) and may hide
    components (:func:`keep_indices`, :data:`cartpole_no_velocity`) or corrupt them
    (:func:`gaussian_noise`); it gets a fresh key every call. Outside :class:`VecEnv` it is
    vmapped over the batch. The new observation space is ``observation_space`` if given, else
    an unbounded ``Box`` of the shape ``obs_fn`` returns.
    """

    def __init__(
        self, env: Environment, obs_fn: ObsFn, observation_space: Space | None = None
    ) -> None:
        super().__init__(env)
        if not callable(obs_fn):
            raise ValueError(f"obs_fn must be callable (key, obs) -> obs, got {obs_fn!r}")
        self.obs_fn = obs_fn
        self._space = observation_space

    def _apply(self, key: jax.Array, obs: jax.Array, params: Any) -> jax.Array:
        inner = self.env.observation_space(params).shape
        batch = obs.shape[: obs.ndim - len(inner)]
        if not batch:
            return self.obs_fn(key, obs)
        flat = obs.reshape((-1, *inner))
        keys = jax.random.split(key, flat.shape[0])
        out = jax.vmap(self.obs_fn)(keys, flat)
        return out.reshape(batch + out.shape[1:])

    def reset(
        self, key: jax.Array, params: Any = None
    ) -> tuple[jax.Array, PartialObservationState]:
        key_reset, key_obs = jax.random.split(key)
        obs, env_state = self.env.reset(key_reset, params)
        return self._apply(key_obs, obs, params), PartialObservationState(env_state)

    def step(
        self, key: jax.Array, state: PartialObservationState, action: jax.Array, params: Any = None
    ) -> StepResult:
        key_step, key_obs, key_final = jax.random.split(key, 3)
        obs, env_state, reward, terminated, truncated, info = self.env.step(
            key_step, state.env_state, action, params
        )
        info = map_final_obs(info, lambda o: self._apply(key_final, o, params))
        obs = self._apply(key_obs, obs, params)
        return obs, PartialObservationState(env_state), reward, terminated, truncated, info

    def observation_space(self, params: Any = None) -> Space:
        if self._space is not None:
            return self._space
        inner = self.env.observation_space(params)
        dummy = jax.ShapeDtypeStruct(inner.shape, inner.dtype)
        out = jax.eval_shape(self.obs_fn, jax.random.key(0), dummy)
        return Box(-jnp.inf, jnp.inf, tuple(out.shape), out.dtype)


def keep_indices(indices: Sequence[int]) -> ObsFn:
    """Observation function keeping only ``obs[..., indices]`` (hides the rest)."""
    idx = tuple(int(i) for i in indices)
    if not idx:
        raise ValueError("keep_indices needs at least one index")
    index_array = jnp.asarray(idx)

    def obs_fn(key: jax.Array, obs: jax.Array) -> jax.Array:
        del key
        return obs[..., index_array]

    return obs_fn


def gaussian_noise(std: float | jax.Array) -> ObsFn:
    """Observation function adding ``N(0, std^2)`` noise (``std`` scalar or ``[*obs_shape]``)."""

    def obs_fn(key: jax.Array, obs: jax.Array) -> jax.Array:
        noise = jax.random.normal(key, obs.shape, jnp.float32)
        return (obs + jnp.asarray(std, jnp.float32) * noise).astype(obs.dtype)

    return obs_fn


cartpole_no_velocity: ObsFn = keep_indices((0, 2))
"""CartPole observing only cart position and pole angle (velocities hidden)."""

pendulum_no_velocity: ObsFn = keep_indices((0, 1))
"""Pendulum observing only ``[cos th, sin th]`` (angular velocity hidden)."""


__all__ = [
    "NormalizeObservation",
    "NormalizeObservationState",
    "ObsFn",
    "PartialObservation",
    "PartialObservationState",
    "cartpole_no_velocity",
    "gaussian_noise",
    "keep_indices",
    "pendulum_no_velocity",
]
