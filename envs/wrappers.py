"""Pure, composable environment wrappers.

Every wrapper is an :class:`~envs.core.Environment` that wraps another one, passes the *base*
env's ``params`` through unchanged and keeps its own state record around the inner state
(``state.env_state``). All are jit- and vmap-able. The usual stack for a learner::

    env = VecEnv(EpisodeStatistics(AutoReset(base_env)), num_envs)
    obs, state = env.reset(key, params)  # obs [N, *obs_shape]; ONE key, split inside
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)
    info["final_obs"]       # [N, *obs_shape] obs reached before the auto-reset
    info["episode_return"]  # [N] return of the episode that ended here (valid where done)
    info["episode_length"]  # [N] its length (valid where done)

Ordering rules:

* :class:`AutoReset` calls the inner ``reset``, which re-creates the inner wrappers' states.
  Wrappers whose state must survive episodes (:class:`NormalizeObservation`'s running
  statistics) therefore go *outside* ``AutoReset``; per-episode ones (:class:`TimeLimit`,
  :class:`PartialObservation`) go inside. :class:`EpisodeStatistics` works either way.
* Wrappers that change observations also transform ``info["final_obs"]`` when an inner
  ``AutoReset`` put it there, so ``final_obs`` always lives in the same space as ``obs``.
* :class:`VecEnv` keeps the per-env spaces (like Gymnasium's ``single_observation_space``);
  wrappers outside it see batched arrays and handle the extra leading axis.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from envs.core import Environment, StepResult
from envs.spaces import Box, Space

ObsFn = Callable[[jax.Array, jax.Array], jax.Array]  # (key, obs) -> obs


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


def _map_final_obs(info: dict[str, Any], fn: Callable[[jax.Array], jax.Array]) -> dict[str, Any]:
    return {**info, "final_obs": fn(info["final_obs"])} if "final_obs" in info else info


# --------------------------------------------------------------------------- episodes


@flax.struct.dataclass
class AutoResetState:
    env_state: Any


class AutoReset(Wrapper):
    """Reset the inner env when an episode ends (``terminated | truncated``).

    The returned ``obs``/``state`` are those of the fresh episode; the observation reached by
    the step itself is kept in ``info["final_obs"]`` (equal to ``obs`` where not done), so
    learners can bootstrap a truncated step from ``V(final_obs)``. ``reward``, ``terminated``
    and ``truncated`` are those of the step.

    The reset is computed under ``jax.lax.cond`` on the done flag, so a single (un-vmapped)
    env only pays for a reset when an episode ends. Under ``vmap`` (e.g. inside
    :class:`VecEnv`) ``cond`` becomes ``select`` and both branches run every step; that is
    cheap for classic control but is the usual cost of batched auto-reset.
    """

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, AutoResetState]:
        obs, state = self.env.reset(key, params)
        return obs, AutoResetState(state)

    def step(
        self, key: jax.Array, state: AutoResetState, action: jax.Array, params: Any = None
    ) -> StepResult:
        key_step, key_reset = jax.random.split(key)
        obs, env_state, reward, terminated, truncated, info = self.env.step(
            key_step, state.env_state, action, params
        )
        done = jnp.logical_or(terminated, truncated)
        new_obs, new_state = jax.lax.cond(
            done,
            lambda: self.env.reset(key_reset, params),
            lambda: (obs, env_state),
        )
        info = {**info, "final_obs": obs}
        return new_obs, AutoResetState(new_state), reward, terminated, truncated, info


@flax.struct.dataclass
class TimeLimitState:
    env_state: Any
    time: jax.Array  # [] int32 steps in this episode


class TimeLimit(Wrapper):
    """Truncate episodes after ``max_steps`` steps (on top of the env's own limit).

    ``truncated`` is ``inner_truncated | (time >= max_steps)``, masked by ``~terminated``
    (the two are never both true). Put it inside :class:`AutoReset`.
    """

    def __init__(self, env: Environment, max_steps: int):
        super().__init__(env)
        if not isinstance(max_steps, int) or isinstance(max_steps, bool) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive int, got {max_steps!r}")
        self.max_steps = max_steps

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, TimeLimitState]:
        obs, state = self.env.reset(key, params)
        return obs, TimeLimitState(state, jnp.zeros((), jnp.int32))

    def step(
        self, key: jax.Array, state: TimeLimitState, action: jax.Array, params: Any = None
    ) -> StepResult:
        obs, env_state, reward, terminated, truncated, info = self.env.step(
            key, state.env_state, action, params
        )
        time = state.time + 1
        truncated = jnp.logical_and(jnp.logical_or(truncated, time >= self.max_steps), ~terminated)
        return obs, TimeLimitState(env_state, time), reward, terminated, truncated, info


@flax.struct.dataclass
class EpisodeStatisticsState:
    env_state: Any
    episode_return: jax.Array  # [] float32 return so far in the running episode
    episode_length: jax.Array  # [] int32 steps so far in the running episode


class EpisodeStatistics(Wrapper):
    """Track undiscounted return and length of each episode.

    ``info["episode_return"]`` / ``info["episode_length"]`` hold the totals *including* this
    step; they are the finished episode's statistics where ``terminated | truncated`` (and the
    running totals elsewhere). The running totals restart at zero after a done step, so this
    works both outside and inside :class:`AutoReset`. Outside :class:`VecEnv` the totals are
    batched like the rewards.
    """

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, EpisodeStatisticsState]:
        obs, state = self.env.reset(key, params)
        batch = obs.shape[: obs.ndim - len(self.observation_space(params).shape)]
        return obs, EpisodeStatisticsState(
            state, jnp.zeros(batch, jnp.float32), jnp.zeros(batch, jnp.int32)
        )

    def step(
        self, key: jax.Array, state: EpisodeStatisticsState, action: jax.Array, params: Any = None
    ) -> StepResult:
        obs, env_state, reward, terminated, truncated, info = self.env.step(
            key, state.env_state, action, params
        )
        episode_return = state.episode_return + reward.astype(jnp.float32)
        episode_length = state.episode_length + 1
        done = jnp.logical_or(terminated, truncated)
        new_state = EpisodeStatisticsState(
            env_state,
            jnp.where(done, 0.0, episode_return),
            jnp.where(done, 0, episode_length),
        )
        info = {**info, "episode_return": episode_return, "episode_length": episode_length}
        return obs, new_state, reward, terminated, truncated, info


# --------------------------------------------------------------------------- batching


class VecEnv(Wrapper):
    """``num_envs`` independent copies of ``env`` stepped together with ``jax.vmap``.

    ``reset(key)`` and ``step(key, ...)`` take ONE key and split it into ``num_envs``;
    ``action`` is ``[N, ...]`` and every output gains a leading ``[N]`` axis. ``params`` are
    shared by all copies (to vary physics per env, ``jax.vmap`` the wrapped env yourself with
    ``in_axes=0`` on params). ``observation_space`` / ``action_space`` are the per-env
    spaces; the batch size is ``self.num_envs``.
    """

    def __init__(self, env: Environment, num_envs: int):
        super().__init__(env)
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        self.num_envs = num_envs

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, Any]:
        params = self._params(params)
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.reset, in_axes=(0, None))(keys, params)

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        params = self._params(params)
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(keys, state, action, params)

    def __repr__(self) -> str:
        return f"VecEnv({self.env!r}, num_envs={self.num_envs})"


# --------------------------------------------------------------------------- observations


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
        info = _map_final_obs(info, lambda o: self._normalize(state, o))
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
        info = _map_final_obs(info, lambda o: self._apply(key_final, o, params))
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


# --------------------------------------------------------------------------- actions


def _box_bounds(space: Space, wrapper: str) -> tuple[jax.Array, jax.Array]:
    if not isinstance(space, Box):
        raise ValueError(f"{wrapper} needs a Box action space, got {type(space).__name__}")
    low = jnp.broadcast_to(jnp.asarray(space.low, jnp.float32), space.shape)
    high = jnp.broadcast_to(jnp.asarray(space.high, jnp.float32), space.shape)
    return low, high


class ClipAction(Wrapper):
    """Clip continuous actions to the inner env's ``Box`` before stepping.

    Any real action is accepted; unlike Gymnasium (which then reports an unbounded space) the
    exposed ``action_space`` stays the inner ``Box``, so agents can still read its bounds.
    """

    def __init__(self, env: Environment):
        super().__init__(env)
        _box_bounds(env.action_space(env.default_params), "ClipAction")

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        low, high = _box_bounds(self.env.action_space(params), "ClipAction")
        return self.env.step(key, state, jnp.clip(action, low, high), params)


class RescaleAction(Wrapper):
    """Accept actions in ``[low, high]`` (default ``[-1, 1]``) and map them affinely to the
    inner env's ``Box``: ``env_low + (a - low) * (env_high - env_low) / (high - low)``.

    No clipping (wrap in :class:`ClipAction` for that: ``ClipAction(RescaleAction(env))``).
    """

    def __init__(self, env: Environment, low: float = -1.0, high: float = 1.0):
        super().__init__(env)
        if not low < high:
            raise ValueError(f"RescaleAction needs low < high, got low={low}, high={high}")
        space = env.action_space(env.default_params)
        _box_bounds(space, "RescaleAction")  # type check only
        # NumPy, not jnp: the wrapper may be built inside a jit trace (sweeps build the
        # trainer there), where a jnp bool would be a tracer.
        if not (
            np.isfinite(np.asarray(space.low)).all() and np.isfinite(np.asarray(space.high)).all()
        ):
            raise ValueError("RescaleAction needs a bounded Box action space")
        self.low, self.high = float(low), float(high)

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        env_low, env_high = _box_bounds(self.env.action_space(params), "RescaleAction")
        scale = (env_high - env_low) / (self.high - self.low)
        return self.env.step(key, state, env_low + (action - self.low) * scale, params)

    def action_space(self, params: Any = None) -> Box:
        space = self.env.action_space(params)
        return Box(self.low, self.high, space.shape, jnp.float32)


__all__ = [
    "AutoReset",
    "AutoResetState",
    "ClipAction",
    "EpisodeStatistics",
    "EpisodeStatisticsState",
    "NormalizeObservation",
    "NormalizeObservationState",
    "ObsFn",
    "PartialObservation",
    "PartialObservationState",
    "RescaleAction",
    "TimeLimit",
    "TimeLimitState",
    "VecEnv",
    "Wrapper",
    "cartpole_no_velocity",
    "gaussian_noise",
    "keep_indices",
    "pendulum_no_velocity",
]
