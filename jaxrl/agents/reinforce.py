"""REINFORCE (Williams 1992), with or without a learned state-value baseline.

The Monte-Carlo policy gradient of Sutton & Barto section 13.3/13.4:

    theta <- theta + alpha^theta gamma^t (G_t - b(S_t)) grad log pi(A_t | S_t, theta)
    w     <- w + alpha^w (G_t - v(S_t, w)) grad v(S_t, w)             (baseline only)

on full episodes. Vectorised with fixed shapes: every update resets all ``num_envs`` envs,
runs ``max_episode_steps`` steps, and keeps only each env's FIRST episode (steps after its
end are masked out), so ``t`` is the time since the episode started and every update
learns from exactly ``num_envs`` fresh on-policy episodes, averaging their gradients (one
Adam step each for the policy and the baseline per update). The masked tail is simulated
but never learned from; ``env_steps`` counts only the steps inside the episodes.

Episode ends: terminated -> ``G`` stops; truncated by the env's time limit -> ``G``
bootstraps from ``v(final_obs)`` with a baseline and stops (treats it as terminal, which
biases towards short horizons) without one. An episode still running after
``max_episode_steps`` is cut the same way, so set ``max_episode_steps`` to at least the
env's time limit (CartPole-v1: 500).

The loop is :mod:`jaxrl.agents.on_policy` (a fresh-episode :class:`~jaxrl.agents.on_policy.
OnPolicyAgent`); this module holds the config, the targets and the update rule. The carry is
a :class:`ReinforceState`; trained parameters are ``carry.policy_params``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.wrappers import VecEnv
from jaxrl.agents import on_policy
from jaxrl.agents.budget import UpdateBudget
from jaxrl.agents.on_policy import first_episode_mask
from jaxrl.agents.optim import make_optimizer
from jaxrl.agents.spaces import encoded_obs_shape
from jaxrl.algorithms import Act
from jaxrl.config import check_positive_int, check_range, document_fields
from jaxrl.losses import (
    entropy_loss,
    normalize_advantages,
    policy_gradient_loss,
    value_loss,
)
from jaxrl.nets import ValueNet, policy_for, torso_for
from jaxrl.training import Metrics, Trainer

DEFAULT_EPISODES = 3200  # the run's size when neither total_episodes nor total_timesteps is set


@document_fields
@dataclasses.dataclass(frozen=True)
class ReinforceConfig(UpdateBudget):
    """REINFORCE hyperparameters."""

    num_envs: int = 16  # episodes per update
    max_episode_steps: int = 500  # steps simulated per episode (>= the env's time limit)
    # The run's size, per replica when pmean_axis is set: set at most one of the two (neither:
    # 3200 episodes). total_timesteps counts simulated env steps, num_envs * max_episode_steps
    # per update (the env_steps metric counts the steps inside the learned-from episodes).
    total_episodes: int | None = None
    total_timesteps: int | None = None
    learning_rate: float = 3e-3  # policy step size (alpha^theta)
    value_learning_rate: float = 3e-3  # baseline step size (alpha^w)
    gamma: float = 0.99
    baseline: bool = True  # learned v(s, w) baseline
    discount_weighting: bool = True  # the gamma^t factor of the episodic gradient
    normalize_advantages: bool = False  # standardise G_t - b(S_t) over the batch
    ent_coef: float = 0.0
    max_grad_norm: float = 10.0  # global-norm clipping of each gradient
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    init_log_std: float | None = None  # Gaussian policies only (default 0.0)
    pmean_axis: str | None = None  # data-parallel axis (see jaxrl.agents.ppo)

    def __post_init__(self):
        on_policy.check_common_fields(self, ("num_envs", "max_episode_steps"))
        if self.total_episodes is not None and self.total_timesteps is not None:
            raise ValueError(
                f"total_episodes ({self.total_episodes}) and total_timesteps "
                f"({self.total_timesteps}) both size the run: set one of them"
            )
        if self.total_timesteps is not None:
            check_positive_int("total_timesteps", self.total_timesteps)
            self.check_budget("num_envs * max_episode_steps")
        else:
            check_positive_int("total_episodes", self.episodes)
            if self.episodes < self.num_envs:
                raise ValueError(
                    f"total_episodes ({self.episodes}) must be at least num_envs "
                    f"({self.num_envs}), the episodes of one update"
                )
        check_range("value_learning_rate", self.value_learning_rate, 0.0, low_open=True)
        check_range("ent_coef", self.ent_coef, 0.0)
        check_range("max_grad_norm", self.max_grad_norm, 0.0, low_open=True)
        on_policy.check_init_log_std(self)

    @property
    def rollout_length(self) -> int:
        """Steps simulated per env per update: ``max_episode_steps``."""
        return self.max_episode_steps

    @property
    def steps_per_update(self) -> int:
        """Env steps simulated per update: ``num_envs * max_episode_steps``."""
        return self.num_envs * self.max_episode_steps

    @property
    def episodes(self) -> int:
        """Episodes of the run: ``num_envs * num_updates`` (``total_episodes``, default
        3200, without ``total_timesteps``)."""
        if self.total_timesteps is not None:
            return self.num_envs * self.num_updates
        return DEFAULT_EPISODES if self.total_episodes is None else self.total_episodes

    @property
    def num_updates(self) -> int:
        if self.total_timesteps is not None:
            return self.total_timesteps // self.steps_per_update
        return self.episodes // self.num_envs


class ReinforceParams(NamedTuple):
    """``Trainer.params`` of REINFORCE."""

    policy: Any
    value: Any  # None without a baseline


@flax.struct.dataclass
class ReinforceState:
    policy_params: Any
    policy_opt_state: Any
    value_params: Any  # None without a baseline
    value_opt_state: Any  # None without a baseline
    key: jax.Array
    update_step: jax.Array  # [] int32
    env_steps: jax.Array  # [] int32 steps inside the learned-from episodes (all replicas)


def _networks(config: ReinforceConfig, env: Environment, env_params: Any):
    """``(obs_space, act_space, policy, value)``: ``make_train`` and ``make_policy`` both
    build their networks here."""
    obs_space, act_space = on_policy.check_policy_env(config, env, env_params, "REINFORCE")
    shape = encoded_obs_shape(obs_space)
    act = config.activation
    init_log_std = 0.0 if config.init_log_std is None else config.init_log_std
    policy = policy_for(act_space, shape, config.hidden_sizes, act, init_log_std)
    value = ValueNet(torso_for(shape, config.hidden_sizes, act))
    return obs_space, act_space, policy, value


def reinforce_params(state: ReinforceState) -> ReinforceParams:
    """The trainable parameters of a carry (``Trainer.params``)."""
    return ReinforceParams(policy=state.policy_params, value=state.value_params)


class _Learner(NamedTuple):
    """The static pieces of a run (modules, optimizers) bound into the agent's functions."""

    policy: nn.Module
    value: nn.Module
    policy_opt: optax.GradientTransformation
    value_opt: optax.GradientTransformation


def monte_carlo_advantages(
    traj: on_policy.Trajectory, baseline: jax.Array, next_value: jax.Array, config: ReinforceConfig
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(alive [T, N], returns G_t [T, N], advantages gamma^t (G_t - b(S_t)) [T, N])``."""
    alive = first_episode_mask(traj.done)
    returns = on_policy.monte_carlo_returns(
        traj.reward, next_value, traj.terminated, traj.truncated, config.gamma
    )
    advantage = returns - baseline
    if config.normalize_advantages:
        advantage = normalize_advantages(advantage, alive, config.pmean_axis)
    if config.discount_weighting:
        t = jnp.arange(traj.reward.shape[0], dtype=jnp.float32)[:, None]
        advantage = config.gamma**t * advantage
    return alive, returns, advantage


def _init(
    learner: _Learner, config: ReinforceConfig, key: jax.Array, vec_env: VecEnv, env_params: Any
) -> ReinforceState:
    key_policy, key_value, key_env, key_run = jax.random.split(key, 4)
    _, obs = on_policy.reset(key_env, vec_env, env_params)
    policy_params = learner.policy.init(key_policy, obs[0])
    value_params = learner.value.init(key_value, obs[0]) if config.baseline else None
    return ReinforceState(
        policy_params=policy_params,
        policy_opt_state=learner.policy_opt.init(policy_params),
        value_params=value_params,
        value_opt_state=learner.value_opt.init(value_params) if config.baseline else None,
        key=on_policy.replica_key(key_run, config.pmean_axis),
        update_step=jnp.zeros((), jnp.int32),
        env_steps=jnp.zeros((), jnp.int32),
    )


def _behaviour(learner: _Learner, state: ReinforceState) -> tuple[Any, Metrics]:
    def act(key: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        return learner.policy.apply(state.policy_params, obs).sample_and_log_prob(key)

    return act, {}


def reinforce_learn(
    learner: _Learner,
    config: ReinforceConfig,
    state: ReinforceState,
    traj: on_policy.Trajectory,
    key: None = None,
) -> tuple[ReinforceState, Metrics]:
    """One update on ``num_envs`` fresh episodes ``traj [T, N]``: one gradient step for the
    policy and one for the baseline."""
    del key
    policy, value, axis = learner.policy, learner.value, config.pmean_axis
    if config.baseline:
        baseline = value.apply(state.value_params, traj.obs)
        next_value = value.apply(state.value_params, traj.final_obs)
    else:
        baseline = next_value = jnp.zeros_like(traj.reward)
    alive, returns, advantage = monte_carlo_advantages(traj, baseline, next_value, config)

    def policy_loss(params: Any, traj: on_policy.Trajectory) -> tuple[jax.Array, Metrics]:
        dist = policy.apply(params, traj.obs)
        pg = policy_gradient_loss(dist.log_prob(traj.action), advantage, alive)
        entropy = -entropy_loss(dist.entropy(), alive)
        return pg - config.ent_coef * entropy, {"policy_loss": pg, "entropy": entropy}

    policy_params, policy_opt_state, metrics = on_policy.gradient_step(
        policy_loss, learner.policy_opt, state.policy_params, state.policy_opt_state, traj, axis
    )
    state = state.replace(policy_params=policy_params, policy_opt_state=policy_opt_state)
    if config.baseline:

        def baseline_loss(params: Any, traj: on_policy.Trajectory) -> tuple[jax.Array, Metrics]:
            loss = value_loss(value.apply(params, traj.obs), returns, alive)
            return loss, {"value_loss": loss}

        value_params, value_opt_state, value_metrics = on_policy.gradient_step(
            baseline_loss, learner.value_opt, state.value_params, state.value_opt_state, traj, axis
        )
        state = state.replace(value_params=value_params, value_opt_state=value_opt_state)
        metrics = {**metrics, **value_metrics}
    lengths = jnp.sum(alive, axis=0).astype(jnp.float32)
    return state, {**metrics, "episode_length": jnp.mean(lengths)}


def _select(policy: nn.Module, params: Any, obs: jax.Array, key: jax.Array | None) -> jax.Array:
    if isinstance(params, ReinforceParams):
        params = params.policy
    dist = policy.apply(params, obs)
    return dist.mode() if key is None else dist.sample(key)


def reinforce_agent(
    config: ReinforceConfig, env: Environment, env_params: Any
) -> on_policy.OnPolicyAgent:
    """REINFORCE's :class:`~jaxrl.agents.on_policy.OnPolicyAgent` (fresh episodes)."""
    _, _, policy, value = _networks(config, env, env_params)
    learner = _Learner(
        policy=policy,
        value=value,
        policy_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
        value_opt=make_optimizer(config.value_learning_rate, config.max_grad_norm),
    )
    return on_policy.OnPolicyAgent(
        init=functools.partial(_init, learner, config),
        behaviour=functools.partial(_behaviour, learner),
        learn=functools.partial(reinforce_learn, learner, config),
        select=functools.partial(_select, policy),
        config=config,
        params=reinforce_params,
        carry_type=ReinforceState,
        fresh_episodes=True,
        axis_name=config.pmean_axis,
    )


def make_train(config: ReinforceConfig, env: Environment, env_params: Any = None) -> Trainer:
    """REINFORCE on the base env ``env`` (wrapped here with AutoReset/EpisodeStatistics/
    VecEnv): :func:`~jaxrl.agents.on_policy.make_on_policy_train` of :func:`reinforce_agent`."""
    return on_policy.make_on_policy_train(reinforce_agent, config, env, env_params)


def make_policy(config: ReinforceConfig, env: Environment, env_params: Any = None) -> Act:
    """``act(carry_or_params, obs, key=None) -> action`` of REINFORCE: greedy when ``key`` is
    None, else a sample. ``carry_or_params``: the carry, ``Trainer.params(carry)`` (a
    :class:`ReinforceParams`) or the bare policy parameters ``carry.policy_params``."""
    return on_policy.make_on_policy_policy(reinforce_agent, config, env, env_params)


__all__ = [
    "ReinforceConfig",
    "ReinforceParams",
    "ReinforceState",
    "make_policy",
    "make_train",
    "monte_carlo_advantages",
    "reinforce_agent",
    "reinforce_learn",
    "reinforce_params",
]
