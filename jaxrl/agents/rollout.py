"""Rollout collection shared by the on-policy agents (REINFORCE, A2C, PPO).

* :func:`make_vec_env` stacks the wrappers every agent uses,
  ``VecEnv(EpisodeStatistics(AutoReset(env)), num_envs)``;
* :func:`rollout` runs a policy for ``T`` steps in all ``N`` envs (``lax.scan``) and
  returns a :class:`Trajectory` ``[T, N]`` that keeps ``terminated`` and ``truncated``
  apart and stores ``final_obs`` (the observation reached *before* the auto-reset), so
  learners bootstrap truncated steps from ``V(final_obs)``;
* :func:`collect_gae_batch` is the actor-critic pipeline of A2C and PPO on top of it:
  act, roll out, evaluate ``V(s_t)`` and ``V(s'_t)``, compute GAE, fold the observations
  into the running normaliser;
* data-parallel helpers: with ``axis_name`` set (a ``vmap``/``shard_map`` axis over
  replicas that each run their own slice of the envs) :func:`replica_key` decorrelates the
  env streams, and statistics are averaged with ``lax.pmean``/``psum``.

Observations are encoded by :func:`jaxrl.agents.spaces.encode_obs` (one-hot for ``Discrete``
observation spaces, float32 otherwise), the step the off-policy loop shares.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Box, Discrete, Space
from envs.wrappers import AutoReset, EpisodeStatistics, VecEnv
from jaxrl.agents.optim import make_optimizer
from jaxrl.agents.spaces import encode_obs, encoded_obs_shape, env_action, network_obs_shape
from jaxrl.config import (
    check_choice,
    check_finite_fields,
    check_hidden_sizes,
    check_positive_int,
    check_range,
)
from jaxrl.nets import ACTIVATIONS, ActorCritic, actor_critic_for
from jaxrl.returns import gae_advantages
from jaxrl.running_stats import RunningStats, init_stats, normalize, update_stats

ActFn = Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]  # (key, obs) -> (a, logp)


# --------------------------------------------------------------------------- spaces


def check_spaces(env: Environment, env_params: Any, agent: str) -> tuple[Space, Space]:
    """The env's ``(observation_space, action_space)``; ``ValueError`` if unsupported."""
    obs_space, act_space = env.observation_space(env_params), env.action_space(env_params)
    if not isinstance(act_space, Discrete | Box) or (
        isinstance(act_space, Box) and len(act_space.shape) != 1
    ):
        raise ValueError(f"{agent} needs a Discrete or 1-D Box action space, got {act_space!r}")
    network_obs_shape(obs_space, agent)
    return obs_space, act_space


# --------------------------------------------------------------------------- rollouts


class Trajectory(NamedTuple):
    """``T`` steps of ``N`` envs; every field is ``[T, N, ...]``."""

    obs: jax.Array  # [T, N, *obs] encoded s_t (not normalised)
    action: jax.Array  # [T, N, *act] a_t as sampled (before clipping to the Box)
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
) -> tuple[Any, jax.Array, Trajectory]:
    """Run ``act_fn(key, obs [N, *obs]) -> (action [N, ...], log_prob [N])`` for ``length``
    steps; returns ``(env_state, obs, trajectory [length, N])``."""
    obs_space = vec_env.observation_space(env_params)
    act_space = vec_env.action_space(env_params)

    def step(carry, key):
        env_state, obs = carry
        key_act, key_env = jax.random.split(key)
        action, log_prob = act_fn(key_act, obs)
        next_obs, env_state, reward, terminated, truncated, info = vec_env.step(
            key_env, env_state, env_action(act_space, action), env_params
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


def episode_return_mean(
    episode_return: jax.Array, done: jax.Array, axis_name: str | None = None
) -> jax.Array:
    """Mean return of the episodes that ended (``done``); ``nan`` if none did."""
    total = jnp.sum(jnp.where(done, episode_return, 0.0))
    count = jnp.sum(done.astype(jnp.float32))
    total, count = psum(total, axis_name), psum(count, axis_name)
    return jnp.where(count > 0, total / jnp.maximum(count, 1.0), jnp.nan)


# --------------------------------------------------------------------------- data parallel


def pmean(x: Any, axis_name: str | None) -> Any:
    """``lax.pmean`` over ``axis_name`` (identity when ``None``), for pytrees."""
    return x if axis_name is None else jax.lax.pmean(x, axis_name)


def psum(x: Any, axis_name: str | None) -> Any:
    """``lax.psum`` over ``axis_name`` (identity when ``None``), for pytrees."""
    return x if axis_name is None else jax.lax.psum(x, axis_name)


def replica_key(key: jax.Array, axis_name: str | None) -> jax.Array:
    """``key`` folded with the replica index, so replicas sample different env streams."""
    return key if axis_name is None else jax.random.fold_in(key, jax.lax.axis_index(axis_name))


def update_obs_stats(stats: RunningStats, obs: jax.Array, axis_name: str | None) -> RunningStats:
    """Fold ``obs [..., *obs]`` into ``stats``; with ``axis_name`` the batch is the union of
    every replica's (equal-sized) batch, so all replicas keep identical statistics."""
    if axis_name is None:
        return update_stats(stats, obs)
    batch = obs.reshape((-1,) + stats.mean.shape)
    b_mean = jax.lax.pmean(jnp.mean(batch, axis=0), axis_name)
    b_var = jax.lax.pmean(jnp.mean((batch - b_mean) ** 2, axis=0), axis_name)
    b_count = jax.lax.psum(jnp.asarray(batch.shape[0], jnp.float32), axis_name)
    total = stats.count + b_count
    delta = b_mean - stats.mean
    mean = stats.mean + delta * b_count / total
    m2 = stats.var * stats.count + b_var * b_count + delta**2 * stats.count * b_count / total
    return RunningStats(mean=mean, var=m2 / total, count=total)


# --------------------------------------------------------------------------- actor-critic


@flax.struct.dataclass
class ActorCriticState:
    """The carry of A2C and PPO. Trained parameters: ``params`` (with ``obs_stats``)."""

    params: Any  # ActorCritic parameters
    opt_state: Any
    obs_stats: RunningStats  # observation normaliser (unused unless normalize_observations)
    env_state: Any  # VecEnv state [N]
    obs: jax.Array  # [N, *obs] current encoded observations
    key: jax.Array
    update_step: jax.Array  # [] int32 updates done


class Batch(NamedTuple):
    """Flattened actor-critic training data; every field is ``[B, ...]`` with ``B = T * N``."""

    obs: jax.Array  # [B, *obs] as the policy saw it (normalised if enabled)
    action: jax.Array  # [B, *act]
    log_prob: jax.Array  # [B] behaviour log-probabilities
    value: jax.Array  # [B] V(s_t) at collection time
    advantage: jax.Array  # [B] GAE
    target: jax.Array  # [B] value targets (lambda-returns) = advantage + value


def init_actor_critic(
    key: jax.Array,
    network: nn.Module,
    optimizer: Any,
    vec_env: VecEnv,
    env_params: Any,
    axis_name: str | None,
) -> ActorCriticState:
    """Fresh carry. Parameters depend on ``key`` only (identical on every replica)."""
    key_params, key_env, key_run = jax.random.split(key, 3)
    env_state, obs = reset(replica_key(key_env, axis_name), vec_env, env_params)
    params = network.init(key_params, obs[0])
    return ActorCriticState(
        params=params,
        opt_state=optimizer.init(params),
        obs_stats=init_stats(obs.shape[1:]),
        env_state=env_state,
        obs=obs,
        key=replica_key(key_run, axis_name),
        update_step=jnp.zeros((), jnp.int32),
    )


def observation_normalizer(stats: RunningStats, enabled: bool) -> Callable[[jax.Array], jax.Array]:
    return (lambda o: normalize(stats, o)) if enabled else (lambda o: o)


def collect_gae_batch(
    key: jax.Array,
    state: ActorCriticState,
    network: nn.Module,
    vec_env: VecEnv,
    env_params: Any,
    *,
    length: int,
    gamma: float | jax.Array,
    gae_lambda: float | jax.Array,
    reward_scaling: float | jax.Array,
    normalize_observations: bool,
    axis_name: str | None,
) -> tuple[ActorCriticState, Batch, jax.Array]:
    """Roll out ``length`` steps with the current policy and build the GAE batch.

    The batch is normalised with the statistics the policy acted with (so its
    log-probabilities are those of the data); the statistics are updated afterwards.
    Returns ``(state with new env state / obs / obs_stats, batch, mean episode return)``.
    """
    norm = observation_normalizer(state.obs_stats, normalize_observations)

    def act(key, obs):
        dist = network.apply(state.params, norm(obs), method=lambda m, o: m.policy(o))
        return dist.sample_and_log_prob(key)

    env_state, obs, traj = rollout(
        key, vec_env, env_params, state.env_state, state.obs, act, length
    )
    obs_n, final_n = norm(traj.obs), norm(traj.final_obs)
    value = network.apply(state.params, obs_n, method=lambda m, o: m.value(o))
    next_value = network.apply(state.params, final_n, method=lambda m, o: m.value(o))
    gae = jax.vmap(gae_advantages, in_axes=(1, 1, 1, 1, 1, None, None), out_axes=1)
    advantage = gae(
        traj.reward * reward_scaling,
        value,
        next_value,
        traj.terminated,
        traj.truncated,
        gamma,
        gae_lambda,
    )
    batch = Batch(obs_n, traj.action, traj.log_prob, value, advantage, advantage + value)
    batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
    stats = state.obs_stats
    if normalize_observations:
        stats = update_obs_stats(stats, traj.obs, axis_name)
    state = state.replace(env_state=env_state, obs=obs, obs_stats=stats)
    return state, batch, episode_return_mean(traj.episode_return, traj.done, axis_name)


# --------------------------------------------------------------------------- configs


def check_actor_critic_config(config: Any) -> None:
    """``__post_init__`` checks of the fields A2C and PPO configs share (run first)."""
    check_finite_fields(config)
    check_positive_int("num_envs", config.num_envs)
    check_positive_int("unroll_length", config.unroll_length)
    check_positive_int("total_timesteps", config.total_timesteps)
    check_range("learning_rate", config.learning_rate, 0.0, low_open=True)
    check_range("gamma", config.gamma, 0.0, 1.0)
    check_range("gae_lambda", config.gae_lambda, 0.0, 1.0)
    check_range("ent_coef", config.ent_coef, 0.0)
    check_range("vf_coef", config.vf_coef, 0.0)
    check_range("max_grad_norm", config.max_grad_norm, 0.0, low_open=True)
    check_range("reward_scaling", config.reward_scaling, 0.0, low_open=True)
    check_choice("activation", config.activation, tuple(ACTIVATIONS))
    check_hidden_sizes("hidden_sizes", config.hidden_sizes)
    if config.pmean_axis is not None and not isinstance(config.pmean_axis, str):
        raise ValueError(f"pmean_axis must be None or an axis name, got {config.pmean_axis!r}")
    if config.init_log_std is not None:
        check_range("init_log_std", config.init_log_std, -20.0, 5.0)


def check_actor_critic_env(
    config: Any, env: Environment, env_params: Any, agent: str
) -> tuple[Space, Space]:
    """The env's spaces; ``ValueError`` for unsupported ones and continuous-only settings."""
    obs_space, act_space = check_spaces(env, env_params, agent)
    if isinstance(act_space, Discrete) and config.init_log_std is not None:
        raise ValueError(
            f"init_log_std is for continuous (Box) action spaces; {env.name} has {act_space!r}"
        )
    return obs_space, act_space


def build_actor_critic(config: Any, obs_space: Space, act_space: Space) -> ActorCritic:
    """Separate policy / value MLPs (or CNNs) of ``config.hidden_sizes``."""
    init_log_std = 0.0 if config.init_log_std is None else config.init_log_std
    return actor_critic_for(
        act_space,
        encoded_obs_shape(obs_space),
        config.hidden_sizes,
        config.activation,
        init_log_std,
    )


def build_actor_critic_agent(
    config: Any, env: Environment, env_params: Any, agent: str
) -> tuple[Space, Space, ActorCritic]:
    """``(obs_space, act_space, network)`` of A2C/PPO: ``make_train`` and ``make_policy``
    both build their network here."""
    obs_space, act_space = check_actor_critic_env(config, env, env_params, agent)
    return obs_space, act_space, build_actor_critic(config, obs_space, act_space)


def actor_critic_params(state: ActorCriticState) -> Any:
    """``Trainer.params`` of A2C/PPO: the policy and value network parameters."""
    return state.params


def actor_critic_optimizer(config: Any, steps_per_update: int) -> optax.GradientTransformation:
    """A2C/PPO's :func:`~jaxrl.agents.optim.make_optimizer`: ``clip_by_global_norm(
    max_grad_norm)`` + Adam (eps 1e-5). With ``anneal_lr`` the rate falls linearly per update
    (``steps_per_update`` optimizer steps) to 0 after ``num_updates`` (CleanRL's schedule)."""
    if config.anneal_lr:
        num_updates = config.num_updates

        def learning_rate(count):
            done = (count // steps_per_update).astype(jnp.float32)
            return config.learning_rate * (1.0 - done / num_updates)

    else:
        learning_rate = config.learning_rate
    return make_optimizer(learning_rate, config.max_grad_norm, eps=1e-5)


def act_with(
    network: nn.Module,
    act_space: Space,
    obs_space: Space,
    normalize_observations: bool,
) -> Callable[[Any, jax.Array, jax.Array | None], jax.Array]:
    """The ``act(params_or_carry, obs, key)`` of A2C/PPO's ``make_policy``.

    ``params_or_carry`` is an :class:`ActorCriticState` or its ``params`` (only when
    observations are not normalised). ``obs`` is a raw env observation, batched or not;
    ``key=None`` acts greedily (argmax / Gaussian mean). Actions are clipped to a Box.
    """

    def act(params_or_carry: Any, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        if isinstance(params_or_carry, ActorCriticState):
            params, stats = params_or_carry.params, params_or_carry.obs_stats
        elif normalize_observations:
            raise ValueError(
                "normalize_observations=True: pass the whole carry (it holds obs_stats), "
                "not only its params"
            )
        else:
            params, stats = params_or_carry, None
        x = encode_obs(obs_space, obs)
        if normalize_observations:
            x = normalize(stats, x)
        dist = network.apply(params, x, method=lambda m, o: m.policy(o))
        action = dist.mode() if key is None else dist.sample(key)
        return env_action(act_space, action)

    return act


__all__ = [
    "ActFn",
    "ActorCriticState",
    "Batch",
    "Trajectory",
    "act_with",
    "actor_critic_optimizer",
    "actor_critic_params",
    "build_actor_critic",
    "build_actor_critic_agent",
    "check_actor_critic_config",
    "check_actor_critic_env",
    "check_spaces",
    "collect_gae_batch",
    "encode_obs",
    "encoded_obs_shape",
    "env_action",
    "episode_return_mean",
    "init_actor_critic",
    "make_vec_env",
    "observation_normalizer",
    "pmean",
    "psum",
    "replica_key",
    "reset",
    "rollout",
    "update_obs_stats",
]
