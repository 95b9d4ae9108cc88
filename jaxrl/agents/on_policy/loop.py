"""The rollout-and-learn loop shared by every on-policy agent (REINFORCE, A2C, PPO, PQN).

An agent supplies an :class:`OnPolicyAgent` (pure functions ``init``, ``behaviour``,
``learn``, ``select``, ``params`` and the config that sizes the loop); :func:`make_on_policy_train`
wraps the env (:func:`~jaxrl.agents.on_policy.rollout.make_vec_env`) and returns a
:class:`~jaxrl.training.Trainer` whose ``update`` is one training iteration:

1. ``key, key_1, key_2 = split(carry.key, 3)``. Streaming agents (A2C, PPO, PQN) continue
   the envs from ``carry.env_state`` / ``carry.obs``, roll out with ``key_1`` and learn with
   ``key_2``. Fresh-episode agents (``fresh_episodes``, REINFORCE) reset every env with
   ``key_1``, roll out with ``key_2`` and learn only from each env's first episode.
2. :func:`~jaxrl.agents.on_policy.rollout.rollout` of ``rollout_length`` steps with the
   ``act`` that ``behaviour(carry)`` returns, on observations normalised by
   ``carry.obs_stats`` when ``normalize_observations``; the env gets the agent's
   ``postprocess`` of each action (the trajectory keeps the action as sampled).
3. ``learn(carry, trajectory, key_2)`` on the trajectory ``[T, N]`` (observations
   normalised with the statistics the policy acted with); the statistics are updated
   afterwards.
4. ``update_step`` and ``env_steps`` advance; ``env_steps`` counts the learned-from steps of
   every replica. Metrics: the agent's (``pmean`` over ``axis_name``), ``env_steps`` and
   ``episode_return``.

:func:`make_on_policy_policy` is the matching ``act(carry_or_params, obs, key=None)``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.wrappers import VecEnv
from jaxrl.agents.on_policy.advantages import first_episode_mask
from jaxrl.agents.on_policy.parallel import pmean, psum, replica_key, update_obs_stats
from jaxrl.agents.on_policy.rollout import (
    ActFn,
    Trajectory,
    episode_return_mean,
    make_vec_env,
    reset,
    rollout,
)
from jaxrl.agents.spaces import encode_obs, env_action
from jaxrl.algorithms import Act, acting_params
from jaxrl.running_stats import RunningStats, init_stats, normalize
from jaxrl.training import Metrics, Program, Trainer


@flax.struct.dataclass
class OnPolicyState:
    """The carry of the streaming agents (A2C, PPO, PQN). Trained parameters: ``params``
    (with ``obs_stats`` when observations are normalised)."""

    params: Any  # network parameters
    opt_state: Any
    obs_stats: RunningStats  # observation normaliser (unused unless normalize_observations)
    env_state: Any  # VecEnv state [N]
    obs: jax.Array  # [N, *obs] current encoded observations
    key: jax.Array
    update_step: jax.Array  # [] int32 updates done
    env_steps: jax.Array  # [] int32 env steps learned from (all replicas)


def init_on_policy_state(
    network: Any,
    optimizer: optax.GradientTransformation,
    axis_name: str | None,
    key: jax.Array,
    vec_env: VecEnv,
    env_params: Any,
) -> OnPolicyState:
    """Fresh carry. Parameters depend on ``key`` only (identical on every replica)."""
    key_params, key_env, key_run = jax.random.split(key, 3)
    env_state, obs = reset(replica_key(key_env, axis_name), vec_env, env_params)
    params = network.init(key_params, obs[0])
    return OnPolicyState(
        params=params,
        opt_state=optimizer.init(params),
        obs_stats=init_stats(obs.shape[1:]),
        env_state=env_state,
        obs=obs,
        key=replica_key(key_run, axis_name),
        update_step=jnp.zeros((), jnp.int32),
        env_steps=jnp.zeros((), jnp.int32),
    )


def state_params(state: OnPolicyState) -> Any:
    """``Trainer.params`` of an :class:`OnPolicyState` carry: its network parameters."""
    return state.params


def learn_from_batch(
    to_batch: Callable[[Any, Trajectory], Any],
    update: Callable[[jax.Array, Any, Any, Any], tuple[Any, Any, Metrics]],
    state: OnPolicyState,
    traj: Trajectory,
    key: jax.Array,
) -> tuple[OnPolicyState, Metrics]:
    """The ``learn`` of an :class:`OnPolicyState` agent: ``batch = to_batch(params, traj)``
    (targets, flattened to ``[T * N]``), then ``update(key, params, opt_state, batch) ->
    (params, opt_state, metrics)``."""
    batch = to_batch(state.params, traj)
    params, opt_state, metrics = update(key, state.params, state.opt_state, batch)
    return state.replace(params=params, opt_state=opt_state), metrics


class OnPolicyAgent(NamedTuple):
    """What an on-policy agent plugs into the shared loop (functions pure and jittable).

    ``init(key, vec_env, env_params) -> carry``: a fresh carry with fields ``key``,
    ``update_step``, ``env_steps`` (plus ``env_state``, ``obs`` unless ``fresh_episodes``,
    ``obs_stats`` when ``normalize_observations``), by default an :class:`OnPolicyState`
    (:func:`init_on_policy_state`).
    ``behaviour(carry) -> (act, metrics)``: the acting policy of this update,
    ``act(key, obs [N, *obs]) -> (action [N, ...], log_prob [N])``, and per-update metrics.
    ``learn(carry, trajectory [T, N], key) -> (carry, metrics)``: the parameter update
    (``key`` is ``None`` for fresh-episode agents), e.g. :func:`learn_from_batch`.
    ``select(params, obs [..., *obs], key) -> action``: the evaluation policy on encoded
    (normalised) observations, greedy when ``key`` is None; its actions are postprocessed.
    ``postprocess(action) -> env action``: applied to ``act``'s actions before the env
    (and the Box clip) sees them, e.g. ``tanh`` of a tanh-normal policy's pre-tanh sample;
    ``None``: the identity.
    ``config``: the run's sizes, ``num_envs``, ``rollout_length`` (steps per env per
    update) and ``num_updates``.
    ``params(carry) -> params``: ``Trainer.params`` and what ``select`` takes.
    """

    init: Callable[[jax.Array, VecEnv, Any], Any]
    behaviour: Callable[[Any], tuple[ActFn, Metrics]]
    learn: Callable[[Any, Trajectory, jax.Array | None], tuple[Any, Metrics]]
    select: Callable[[Any, jax.Array, jax.Array | None], jax.Array]
    config: Any
    params: Callable[[Any], Any] = state_params
    postprocess: Callable[[jax.Array], jax.Array] | None = None
    carry_type: type = OnPolicyState  # the class of the carries ``init`` returns
    fresh_episodes: bool = False  # reset every env each update, learn from first episodes
    normalize_observations: bool = False
    axis_name: str | None = None  # data-parallel axis (see jaxrl.agents.ppo)


class _Context(NamedTuple):
    """Static pieces bound into :func:`_update` with ``functools.partial``."""

    agent: OnPolicyAgent
    vec_env: VecEnv
    env_params: Any


class _Static(NamedTuple):
    """What the program's functions close over: nothing numeric (the config is their first
    argument, and the agent is built from it at trace time)."""

    build: Callable[[Any, Environment, Any], OnPolicyAgent]
    env: Environment
    vec_env: VecEnv
    env_params: Any

    def context(self, config: Any) -> _Context:
        return _Context(
            self.build(config, self.env, self.env_params), self.vec_env, self.env_params
        )


def _program_init(static: _Static, config: Any, key: jax.Array) -> Any:
    return static.build(config, static.env, static.env_params).init(
        key, static.vec_env, static.env_params
    )


def _program_update(static: _Static, config: Any, carry: Any) -> tuple[Any, Metrics]:
    return _update(static.context(config), carry)


def _normalizer(agent: OnPolicyAgent, carry: Any) -> Callable[[jax.Array], jax.Array]:
    if agent.normalize_observations:
        return lambda obs: normalize(carry.obs_stats, obs)
    return lambda obs: obs


def _update(ctx: _Context, carry: Any) -> tuple[Any, Metrics]:
    agent, axis = ctx.agent, ctx.agent.axis_name
    key, key_1, key_2 = jax.random.split(carry.key, 3)
    if agent.fresh_episodes:
        env_state, obs = reset(key_1, ctx.vec_env, ctx.env_params)
        key_rollout, key_learn = key_2, None
    else:
        env_state, obs = carry.env_state, carry.obs
        key_rollout, key_learn = key_1, key_2
    norm = _normalizer(agent, carry)
    act, behaviour_metrics = agent.behaviour(carry)

    def act_normalised(key: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        return act(key, norm(obs))

    env_state, obs, traj = rollout(
        key_rollout,
        ctx.vec_env,
        ctx.env_params,
        env_state,
        obs,
        act_normalised,
        agent.config.rollout_length,
        agent.postprocess,
    )
    learned = traj._replace(obs=norm(traj.obs), final_obs=norm(traj.final_obs))
    carry, learn_metrics = agent.learn(carry, learned, key_learn)
    if agent.normalize_observations:
        carry = carry.replace(obs_stats=update_obs_stats(carry.obs_stats, traj.obs, axis))
    if agent.fresh_episodes:
        alive = first_episode_mask(traj.done)  # [T, N]
        steps = psum(jnp.sum(alive.astype(jnp.int32)), axis)
        done = jnp.logical_and(traj.done, alive)
    else:
        carry = carry.replace(env_state=env_state, obs=obs)
        steps = psum(agent.config.num_envs * agent.config.rollout_length, axis)
        done = traj.done
    carry = carry.replace(
        key=key, update_step=carry.update_step + 1, env_steps=carry.env_steps + steps
    )
    metrics = {
        **behaviour_metrics,
        **pmean(learn_metrics, axis),
        "env_steps": carry.env_steps,
        "episode_return": episode_return_mean(traj.episode_return, done, axis),
    }
    return carry, metrics


def make_on_policy_train(
    build: Callable[[Any, Environment, Any], OnPolicyAgent],
    config: Any,
    env: Environment,
    env_params: Any = None,
) -> Trainer:
    """The :class:`~jaxrl.training.Trainer` of ``build(config, env, env_params)`` on the base
    env ``env`` (wrapped here with AutoReset/EpisodeStatistics/VecEnv).

    ``build`` runs here once on the concrete config (its checks), then inside the program
    on the config the program receives (:class:`~jaxrl.training.Program`), so the numeric
    fields are arguments of the compiled program."""
    env_params = env.default_params if env_params is None else env_params
    agent = build(config, env, env_params)
    static = _Static(build, env, make_vec_env(env, agent.config.num_envs), env_params)
    program = Program(
        init=functools.partial(_program_init, static),
        update=functools.partial(_program_update, static),
    )
    return Trainer.from_program(program, config, agent.config.num_updates, agent.params)


def make_on_policy_policy(
    build: Callable[[Any, Environment, Any], OnPolicyAgent],
    config: Any,
    env: Environment,
    env_params: Any = None,
) -> Act:
    """``act(carry_or_params, obs, key=None) -> action`` of ``build(config, env, env_params)``.

    ``carry_or_params`` is a training carry or ``Trainer.params(carry)`` (only when
    observations are not normalised: the carry holds ``obs_stats``). ``obs`` is a raw env
    observation, batched or not; ``key=None`` acts greedily. Actions are clipped to a Box.
    """
    env_params = env.default_params if env_params is None else env_params
    agent = build(config, env, env_params)
    obs_space, act_space = env.observation_space(env_params), env.action_space(env_params)
    carry_required = (
        "normalize_observations=True (the carry holds obs_stats)"
        if agent.normalize_observations
        else None
    )

    def act(carry_or_params: Any, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        params = acting_params(carry_or_params, agent.carry_type, agent.params, carry_required)
        norm = _normalizer(agent, carry_or_params)  # a carry whenever it normalises
        action = agent.select(params, norm(encode_obs(obs_space, obs)), key)
        return env_action(act_space, action)

    return act


__all__ = [
    "OnPolicyAgent",
    "OnPolicyState",
    "init_on_policy_state",
    "learn_from_batch",
    "make_on_policy_policy",
    "make_on_policy_train",
    "state_params",
]
