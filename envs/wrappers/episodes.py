"""Episode bookkeeping: auto-reset, time limits and episode statistics.

:class:`AutoReset` re-creates the inner wrappers' states when an episode ends, so per-episode
wrappers (:class:`TimeLimit`) go inside it; :class:`EpisodeStatistics` works either way.
"""

from __future__ import annotations

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.wrappers.base import Wrapper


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


__all__ = [
    "AutoReset",
    "AutoResetState",
    "EpisodeStatistics",
    "EpisodeStatisticsState",
    "TimeLimit",
    "TimeLimitState",
]
