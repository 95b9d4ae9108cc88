"""Rollout collection shared by the on-policy agents (REINFORCE, A2C, PPO, PQN).

* :func:`make_vec_env` stacks the wrappers every agent uses,
  ``VecEnv(EpisodeStatistics(AutoReset(env)), num_envs)``;
* :func:`rollout` runs a policy for ``T`` steps in all ``N`` envs (``lax.scan``) and
  returns a :class:`Trajectory` ``[T, N]`` that keeps ``terminated`` and ``truncated``
  apart and stores ``final_obs`` (the observation reached *before* the auto-reset), so
  learners bootstrap truncated steps from ``V(final_obs)``; it stores actions as the
  policy sampled them (a tanh-normal policy's pre-tanh ``u``) and steps the env with their
  ``postprocess`` (``tanh(u)``), clipped to a ``Box``;
* :func:`episode_return_mean` is the ``episode_return`` metric of a rollout.

Observations are encoded by :func:`jaxrl.agents.spaces.encode_obs` (one-hot for ``Discrete``
observation spaces, float32 otherwise), the step the off-policy loop shares.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from envs.core import Environment
from envs.spaces import Box, Discrete, Space
from envs.wrappers import AutoReset, EpisodeStatistics, VecEnv
from jaxrl.agents.on_policy.parallel import psum
from jaxrl.agents.spaces import encode_obs, env_action, network_obs_shape

ActFn = Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]  # (key, obs) -> (a, logp)


def check_spaces(env: Environment, env_params: Any, agent: str) -> tuple[Space, Space]:
    """The env's ``(observation_space, action_space)``; ``ValueError`` if unsupported."""
    obs_space, act_space = env.observation_space(env_params), env.action_space(env_params)
    if not isinstance(act_space, Discrete | Box) or (
        isinstance(act_space, Box) and len(act_space.shape) != 1
    ):
        raise ValueError(f"{agent} needs a Discrete or 1-D Box action space, got {act_space!r}")
    network_obs_shape(obs_space, agent)
    return obs_space, act_space


class Trajectory(NamedTuple):
    """``T`` steps of ``N`` envs; every field is ``[T, N, ...]``."""

    obs: jax.Array  # [T, N, *obs] encoded s_t (not normalised)
    action: jax.Array  # [T, N, *act] a_t as sampled (before postprocess and the Box clip)
    log_prob: jax.Array  # [T, N] log pi(a_t | s_t) of the acting policy
    reward: jax.Array  # [T, N] float32
    terminated: jax.Array  # [T, N] bool: s'_t is terminal (no bootstrap)
    truncated: jax.Array  # [T, N] bool: time limit at s'_t (bootstrap from final_obs)
    final_obs: jax.Array  # [T, N, *obs] encoded s'_t reached by a_t, before auto-reset
    episode_return: jax.Array  # [T, N] return of the episode ending at t (valid where done)

    @property
    def done(self) -> jax.Array:
        return jnp.logical_or(self.terminated, self.truncated)


def make_vec_env(env: Environment, num_envs: int) -> VecEnv:
    """``VecEnv(EpisodeStatistics(AutoReset(env)), num_envs)``."""
    return VecEnv(EpisodeStatistics(AutoReset(env)), num_envs)


def reset(key: jax.Array, vec_env: VecEnv, env_params: Any) -> tuple[Any, jax.Array]:
    """``(env_state, obs [N, *obs])`` with encoded observations."""
    obs, env_state = vec_env.reset(key, env_params)
    return env_state, encode_obs(vec_env.observation_space(env_params), obs)


def rollout(
    key: jax.Array,
    vec_env: VecEnv,
    env_params: Any,
    env_state: Any,
    obs: jax.Array,
    act_fn: ActFn,
    length: int,
    postprocess: Callable[[jax.Array], jax.Array] | None = None,
) -> tuple[Any, jax.Array, Trajectory]:
    """Run ``act_fn(key, obs [N, *obs]) -> (action [N, ...], log_prob [N])`` for ``length``
    steps, the env stepped with ``postprocess(action)`` (``None``: the action) clipped to a
    Box; returns ``(env_state, obs [N, *obs], trajectory [length, N])`` holding the actions
    as ``act_fn`` returned them."""
    obs_space = vec_env.observation_space(env_params)
    act_space = vec_env.action_space(env_params)

    def step(carry, key):
        env_state, obs = carry
        key_act, key_env = jax.random.split(key)
        action, log_prob = act_fn(key_act, obs)
        sent = action if postprocess is None else postprocess(action)
        next_obs, env_state, reward, terminated, truncated, info = vec_env.step(
            key_env, env_state, env_action(act_space, sent), env_params
        )
        transition = Trajectory(
            obs=obs,
            action=action,
            log_prob=log_prob,
            reward=jnp.asarray(reward, jnp.float32),
            terminated=terminated,
            truncated=truncated,
            final_obs=encode_obs(obs_space, info["final_obs"]),
            episode_return=info["episode_return"],
        )
        return (env_state, encode_obs(obs_space, next_obs)), transition

    (env_state, obs), traj = jax.lax.scan(step, (env_state, obs), jax.random.split(key, length))
    return env_state, obs, traj


def flatten_steps(tree: Any) -> Any:
    """Merge the leading ``[T, N]`` axes of every leaf into one ``[T * N]`` batch axis."""
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), tree)


def episode_return_mean(
    episode_return: jax.Array, done: jax.Array, axis_name: str | None = None
) -> jax.Array:
    """Mean return of the episodes that ended (``done [T, N]``); ``nan`` if none did."""
    total = jnp.sum(jnp.where(done, episode_return, 0.0))
    count = jnp.sum(done.astype(jnp.float32))
    total, count = psum(total, axis_name), psum(count, axis_name)
    return jnp.where(count > 0, total / jnp.maximum(count, 1.0), jnp.nan)


__all__ = [
    "ActFn",
    "Trajectory",
    "check_spaces",
    "episode_return_mean",
    "flatten_steps",
    "make_vec_env",
    "reset",
    "rollout",
]
