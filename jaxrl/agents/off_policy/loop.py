"""The collect-and-learn loop shared by every off-policy agent (DQN, DDPG, TD3, SAC).

An agent supplies an :class:`OffPolicyAgent` (three pure functions: ``init``, ``explore``,
``learn``); :func:`make_off_policy_train` wraps the env, owns the replay buffer and returns a
:class:`~jaxrl.training.Trainer` whose ``update`` is one training iteration:

1. ``train_frequency`` vectorised env steps (``num_envs`` transitions each). Until
   ``learning_starts`` env steps have been taken, actions are uniform random; afterwards they
   come from ``agent.explore``. Every transition ``(obs, action, reward, final_obs,
   terminated)`` goes to the buffer, where ``final_obs`` is the observation the step reached
   *before* the auto-reset, so time-limit truncations bootstrap correctly and only true
   terminals cut the bootstrap.
2. Once ``learning_starts`` env steps are in the buffer, ``grad_updates_per_step`` calls of
   ``agent.learn`` on fresh uniform minibatches of ``batch_size``. With ``train_frequency=1``
   this is brax's SAC loop (one env step of ``num_envs`` envs, then ``grad_updates_per_step``
   SGD steps); with ``train_frequency=10, grad_updates_per_step=1`` it is CleanRL's DQN loop.

Observations are encoded as every deep agent encodes them (:func:`jaxrl.agents.spaces.
encode_obs`: one-hot for ``Discrete`` observation spaces, float32 otherwise) as they leave
the env, so the buffer, the networks and the policy all see encoded observations. Rewards are
multiplied by ``reward_scaling`` and observations normalised by running statistics
(``normalize_observations``, :mod:`jaxrl.running_stats`) when a minibatch is drawn; the
buffer keeps unnormalised values.

Keys: each iteration splits ``carry.key`` once into all the keys it uses (:class:`_UpdateKeys`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment
from envs.spaces import Box, Discrete, Space
from envs.wrappers import AutoReset, EpisodeStatistics, RescaleAction, VecEnv
from jaxrl.agents.exploration import uniform_actions
from jaxrl.agents.off_policy.config import OffPolicyConfig
from jaxrl.agents.spaces import encode_obs, obs_shape
from jaxrl.replay import ReplayBuffer, Transition, add_batch, init_buffer, sample
from jaxrl.running_stats import RunningStats, init_stats, normalize, update_stats
from jaxrl.training import Metrics, Program, Trainer


class OffPolicyAgent(NamedTuple):
    """What an agent plugs into the shared loop (all pure, jittable).

    Observations reaching ``explore`` and ``learn`` are encoded (:func:`encode_obs`), shape
    :func:`obs_shape` of the env.

    ``init(key) -> learner``: the agent's state (params, targets, optimizer states, counters).
    ``explore(learner, obs [N, *obs_shape], key, env_steps) -> (action [N, ...], metrics)``:
    exploration actions (continuous ones in ``[-1, 1]``); ``env_steps`` drives schedules.
    Before ``learning_starts`` the loop takes uniform actions drawn from the same ``key``
    instead (:func:`~jaxrl.agents.exploration.uniform_actions`; one or the other is used).
    ``learn(learner, batch, key) -> (learner, metrics)``: one gradient update on a
    :class:`~jaxrl.replay.Transition` minibatch (leaves ``[batch_size, ...]``, observations
    already normalised, rewards already scaled).
    ``params(learner) -> params`` (optional): the trainable parameters (``Trainer.params``
    and what the agent's policy accepts in place of the carry).
    """

    init: Callable[[jax.Array], Any]
    explore: Callable[[Any, jax.Array, jax.Array, jax.Array], tuple[jax.Array, Metrics]]
    learn: Callable[[Any, Transition, jax.Array], tuple[Any, Metrics]]
    params: Callable[[Any], Any] | None = None


@flax.struct.dataclass
class OffPolicyCarry:
    """Everything a run carries; ``learner`` holds the agent's trained parameters."""

    learner: Any  # agent-specific state (see each agent's docs)
    buffer: ReplayBuffer  # leaves [buffer_size, ...]
    env_state: Any  # vectorised env state, leaves [N, ...]
    obs: jax.Array  # [N, *obs_shape] current encoded observations (not normalised)
    obs_stats: RunningStats  # running observation statistics (unused unless normalising)
    key: jax.Array
    env_steps: jax.Array  # [] int32 transitions collected so far


class _Context(NamedTuple):
    """Static pieces bound into the loop functions with ``functools.partial``."""

    config: OffPolicyConfig
    env: Environment  # the wrapped, vectorised env
    env_params: Any
    agent: OffPolicyAgent
    action_space: Discrete | Box  # per-env space the agent acts in ([-1, 1] boxes)
    obs_space: Space  # per-env observation space (before encoding)


# --------------------------------------------------------------------------- helpers


def wrap_env(env: Environment, num_envs: int) -> VecEnv:
    """``VecEnv(EpisodeStatistics(AutoReset(env')), num_envs)``, ``env' = RescaleAction(env)``
    for ``Box`` actions (agents act in ``[-1, 1]``)."""
    if isinstance(env.action_space(env.default_params), Box):
        env = RescaleAction(env, -1.0, 1.0)
    return VecEnv(EpisodeStatistics(AutoReset(env)), num_envs)


def _normalize_obs(ctx: _Context, stats: RunningStats, obs: jax.Array) -> jax.Array:
    return normalize(stats, obs) if ctx.config.normalize_observations else obs


def _prepare_batch(ctx: _Context, stats: RunningStats, batch: Transition) -> Transition:
    return batch._replace(
        obs=_normalize_obs(ctx, stats, batch.obs),
        next_obs=_normalize_obs(ctx, stats, batch.next_obs),
        reward=batch.reward * ctx.config.reward_scaling,
    )


# --------------------------------------------------------------------------- the loop


def _init(ctx: _Context, key: jax.Array) -> OffPolicyCarry:
    key_env, key_learner, key_run = jax.random.split(key, 3)
    obs, env_state = ctx.env.reset(key_env, ctx.env_params)
    obs = encode_obs(ctx.obs_space, obs)
    if isinstance(ctx.action_space, Discrete):
        action = jnp.zeros((), jnp.int32)
    else:
        action = jnp.zeros(tuple(ctx.action_space.shape), jnp.float32)
    example = Transition(
        obs=obs[0],
        action=action,
        reward=jnp.zeros((), jnp.float32),
        next_obs=obs[0],
        terminated=jnp.zeros((), bool),
    )
    return OffPolicyCarry(
        learner=ctx.agent.init(key_learner),
        buffer=init_buffer(example, ctx.config.buffer_size),
        env_state=env_state,
        obs=obs,
        obs_stats=init_stats(tuple(obs.shape[1:])),
        key=key_run,
        env_steps=jnp.zeros((), jnp.int32),
    )


class _UpdateKeys(NamedTuple):
    """Every key of one training iteration, from one split of ``carry.key``."""

    carry: jax.Array  # [] the next iteration's key
    collect: jax.Array  # [train_frequency, 2] (act, env) per env step
    learn: jax.Array  # [grad_updates_per_step, 2] (sample, learn) per gradient update


def _update_keys(cfg: OffPolicyConfig, key: jax.Array) -> _UpdateKeys:
    tf, gu = cfg.train_frequency, cfg.grad_updates_per_step
    keys = jax.random.split(key, 1 + 2 * tf + 2 * gu)
    return _UpdateKeys(
        keys[0], keys[1 : 1 + 2 * tf].reshape(tf, 2), keys[1 + 2 * tf :].reshape(gu, 2)
    )


def _collect_step(
    ctx: _Context, carry: OffPolicyCarry, keys: jax.Array
) -> tuple[OffPolicyCarry, tuple[jax.Array, jax.Array, jax.Array, Metrics]]:
    """One vectorised env step: act, step, store the ``num_envs`` transitions.

    ``keys [2]``: (act, env). Warm-up (uniform) and exploration actions share the act key:
    which one is taken depends on ``env_steps`` alone, not on a random draw, so exactly one
    of them is used (and for the agents here both read the same random bits, drawn once).
    """
    cfg = ctx.config
    key_act, key_env = keys[0], keys[1]
    obs_in = _normalize_obs(ctx, carry.obs_stats, carry.obs)
    action, explore_metrics = ctx.agent.explore(carry.learner, obs_in, key_act, carry.env_steps)
    random_action = uniform_actions(ctx.action_space, key_act, cfg.num_envs)
    action = jnp.where(carry.env_steps < cfg.learning_starts, random_action, action)
    obs, env_state, reward, terminated, truncated, info = ctx.env.step(
        key_env, carry.env_state, action, ctx.env_params
    )
    obs = encode_obs(ctx.obs_space, obs)
    transition = Transition(
        obs=carry.obs,
        action=action,
        reward=reward.astype(jnp.float32),
        next_obs=encode_obs(ctx.obs_space, info["final_obs"]),
        terminated=terminated,
    )
    obs_stats = carry.obs_stats
    if cfg.normalize_observations:
        obs_stats = update_stats(obs_stats, carry.obs)
    carry = carry.replace(
        buffer=add_batch(carry.buffer, transition),
        env_state=env_state,
        obs=obs,
        obs_stats=obs_stats,
        env_steps=carry.env_steps + cfg.num_envs,
    )
    done = jnp.logical_or(terminated, truncated)
    return_sum = jnp.sum(jnp.where(done, info["episode_return"], 0.0))
    length_sum = jnp.sum(jnp.where(done, info["episode_length"], 0)).astype(jnp.float32)
    return carry, (return_sum, length_sum, jnp.sum(done), explore_metrics)


def _learn_steps(ctx: _Context, carry: OffPolicyCarry, keys: jax.Array) -> tuple[Any, Metrics]:
    """``grad_updates_per_step`` agent updates on fresh minibatches; metrics averaged.
    ``keys [grad_updates_per_step, 2]``: (sample, learn) per update."""

    def grad_step(learner: Any, step_keys: jax.Array) -> tuple[Any, Metrics]:
        batch = sample(carry.buffer, step_keys[0], ctx.config.batch_size)
        batch = _prepare_batch(ctx, carry.obs_stats, batch)
        return ctx.agent.learn(learner, batch, step_keys[1])

    learner, metrics = jax.lax.scan(grad_step, carry.learner, keys)
    return learner, jax.tree.map(lambda m: jnp.mean(m, axis=0), metrics)


def _update(ctx: _Context, carry: OffPolicyCarry) -> tuple[OffPolicyCarry, Metrics]:
    cfg = ctx.config
    keys = _update_keys(cfg, carry.key)
    carry, (return_sum, length_sum, num_done, explore_metrics) = jax.lax.scan(
        functools.partial(_collect_step, ctx), carry.replace(key=keys.carry), keys.collect
    )
    learn = functools.partial(_learn_steps, ctx)
    metric_shapes = jax.eval_shape(learn, carry, keys.learn)[1]

    def skip(c: OffPolicyCarry, _: jax.Array) -> tuple[Any, Metrics]:
        return c.learner, jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), metric_shapes)

    learning = carry.env_steps >= cfg.learning_starts
    learner, learn_metrics = jax.lax.cond(learning, learn, skip, carry, keys.learn)
    carry = carry.replace(learner=learner)

    episodes = jnp.sum(num_done)
    denom = jnp.maximum(episodes, 1).astype(jnp.float32)
    metrics = {
        "env_steps": carry.env_steps,
        "episode_return": jnp.where(episodes > 0, jnp.sum(return_sum) / denom, jnp.nan),
        "episode_length": jnp.where(episodes > 0, jnp.sum(length_sum) / denom, jnp.nan),
        "episodes": episodes,
        **jax.tree.map(lambda m: m[-1], explore_metrics),
        **learn_metrics,
    }
    return carry, metrics


class _Static(NamedTuple):
    """What the program's functions close over: the context of the concrete config and the
    agent's builder, which :func:`_bind` applies to the config the program receives."""

    ctx: _Context
    build: Callable[[Any], OffPolicyAgent]


def _bind(static: _Static, config: OffPolicyConfig) -> _Context:
    return static.ctx._replace(config=config, agent=static.build(config))


def _program_init(static: _Static, config: OffPolicyConfig, key: jax.Array) -> OffPolicyCarry:
    return _init(_bind(static, config), key)


def _program_update(
    static: _Static, config: OffPolicyConfig, carry: OffPolicyCarry
) -> tuple[OffPolicyCarry, Metrics]:
    return _update(_bind(static, config), carry)


def make_off_policy_train(
    config: OffPolicyConfig,
    env: Environment,
    env_params: Any,
    build: Callable[[OffPolicyConfig], OffPolicyAgent],
) -> Trainer:
    """The :class:`~jaxrl.training.Trainer` of the agent ``build(config)`` on the base env
    ``env``. ``build`` runs here once on the concrete config (its checks), then inside the
    program on the config the program receives (:class:`~jaxrl.training.Program`), so the
    numeric fields are arguments of the compiled program."""
    obs_shape(env, env_params)  # validates the observation space
    venv = wrap_env(env, config.num_envs)
    agent = build(config)
    ctx = _Context(
        config,
        venv,
        env_params,
        agent,
        venv.action_space(env_params),
        venv.observation_space(env_params),
    )
    program = Program(
        init=functools.partial(_program_init, _Static(ctx, build)),
        update=functools.partial(_program_update, _Static(ctx, build)),
    )
    params = None if agent.params is None else functools.partial(_carry_params, agent)
    return Trainer.from_program(program, config, config.num_updates, params)


def _carry_params(agent: OffPolicyAgent, carry: OffPolicyCarry) -> Any:
    return agent.params(carry.learner)


__all__ = ["OffPolicyAgent", "OffPolicyCarry", "make_off_policy_train", "wrap_env"]
