"""Advantage actor-critic (synchronous A2C; Mnih et al. 2016) with GAE, as a :class:`Trainer`.

Vanilla policy gradient with a learned critic: every update collects ``unroll_length``
steps in each of ``num_envs`` envs, computes GAE advantages (bootstrapping truncated steps
from ``V(final_obs)``, terminated ones from nothing) and takes ONE gradient step on

    -mean(A_t log pi(a_t|s_t)) + vf_coef * 0.5 mean((V(s_t) - G^lambda_t)^2) - ent_coef * H.

``gae_lambda = 1`` gives Monte-Carlo advantages within the rollout, ``0`` one-step TD
advantages. Same networks, spaces, observation normalisation, reward scaling and
data-parallel ``pmean_axis`` semantics as :mod:`jaxrl.agents.ppo` (whose one-epoch,
one-minibatch, unclipped special case this is).

The carry is a :class:`~jaxrl.agents.rollout.ActorCriticState`; trained parameters are
``carry.params`` (with ``carry.obs_stats`` when observations are normalised).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from jaxrl.agents.optim import apply_gradients
from jaxrl.agents.rollout import (
    ActorCriticState,
    Batch,
    act_with,
    actor_critic_optimizer,
    actor_critic_params,
    build_actor_critic_agent,
    check_actor_critic_config,
    collect_gae_batch,
    init_actor_critic,
    make_vec_env,
    pmean,
    psum,
)
from jaxrl.losses import normalize_advantages, policy_gradient_loss, value_loss
from jaxrl.training import Trainer


@dataclasses.dataclass(frozen=True)
class A2CConfig:
    """A2C hyperparameters (defaults learn CartPole-v1 in about 100k steps).

    Structural: ``num_envs, unroll_length, total_timesteps, normalize_observations,
    hidden_sizes, activation, anneal_lr, normalize_advantages, pmean_axis``. Numeric (may
    be traced for sweeps): the rest.
    """

    num_envs: int = 16
    unroll_length: int = 8  # steps per env per update
    total_timesteps: int = 200_000  # per replica when pmean_axis is set
    learning_rate: float = 5e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scaling: float = 1.0
    normalize_observations: bool = False
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    anneal_lr: bool = False
    normalize_advantages: bool = False  # over the whole batch
    init_log_std: float | None = None  # Gaussian policies only (default 0.0)
    pmean_axis: str | None = None

    def __post_init__(self):
        check_actor_critic_config(self)
        if self.total_timesteps < self.batch_size:
            raise ValueError(
                f"total_timesteps ({self.total_timesteps}) must be at least one update's "
                f"transitions, num_envs * unroll_length = {self.batch_size}"
            )

    @property
    def rollout_length(self) -> int:
        return self.unroll_length

    @property
    def batch_size(self) -> int:
        """Transitions per update (per replica)."""
        return self.num_envs * self.unroll_length

    @property
    def num_updates(self) -> int:
        return self.total_timesteps // self.batch_size


def a2c_loss(
    params: Any, network: Any, batch: Batch, config: A2CConfig
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Policy-gradient + ``vf_coef`` * value loss - ``ent_coef`` * entropy on the batch."""
    dist, value = network.apply(params, batch.obs)
    advantage = batch.advantage
    if config.normalize_advantages:
        advantage = normalize_advantages(advantage, axis_name=config.pmean_axis)
    pg_loss = policy_gradient_loss(dist.log_prob(batch.action), advantage)
    v_loss = value_loss(value, batch.target)
    entropy = jnp.mean(dist.entropy())
    loss = pg_loss + config.vf_coef * v_loss - config.ent_coef * entropy
    return loss, {"policy_loss": pg_loss, "value_loss": v_loss, "entropy": entropy}


def a2c_update(
    state: ActorCriticState,
    network: Any,
    optimizer: optax.GradientTransformation,
    vec_env: Any,
    env_params: Any,
    config: A2CConfig,
) -> tuple[ActorCriticState, dict[str, jax.Array]]:
    """One A2C iteration: rollout, GAE, one gradient step."""
    key, key_rollout = jax.random.split(state.key)
    state, batch, episode_return = collect_gae_batch(
        key_rollout,
        state,
        network,
        vec_env,
        env_params,
        length=config.rollout_length,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        reward_scaling=config.reward_scaling,
        normalize_observations=config.normalize_observations,
        axis_name=config.pmean_axis,
    )
    grads, metrics = jax.grad(a2c_loss, has_aux=True)(state.params, network, batch, config)
    grads = pmean(grads, config.pmean_axis)
    params, opt_state = apply_gradients(optimizer, grads, state.opt_state, state.params)
    update_step = state.update_step + 1
    state = state.replace(
        params=params,
        opt_state=opt_state,
        key=key,
        update_step=update_step,
    )
    metrics = {
        **pmean(metrics, config.pmean_axis),
        "env_steps": update_step * psum(config.batch_size, config.pmean_axis),
        "episode_return": episode_return,
    }
    return state, metrics


def make_train(config: A2CConfig, env: Environment, env_params: Any = None) -> Trainer:
    """A2C on the base env ``env`` (wrapped here with AutoReset/EpisodeStatistics/VecEnv)."""
    env_params = env.default_params if env_params is None else env_params
    _, _, network = build_actor_critic_agent(config, env, env_params, "A2C")
    optimizer = actor_critic_optimizer(config, 1)
    vec_env = make_vec_env(env, config.num_envs)

    def init(key: jax.Array) -> ActorCriticState:
        return init_actor_critic(key, network, optimizer, vec_env, env_params, config.pmean_axis)

    def update(state: ActorCriticState) -> tuple[ActorCriticState, dict[str, jax.Array]]:
        return a2c_update(state, network, optimizer, vec_env, env_params, config)

    return Trainer(
        init=init, update=update, num_updates=config.num_updates, params=actor_critic_params
    )


def make_policy(config: A2CConfig, env: Environment, env_params: Any = None):
    """``act(carry_or_params, obs, key=None) -> action``; greedy when ``key`` is None.
    Params: ``Trainer.params(carry)`` = ``carry.params``."""
    env_params = env.default_params if env_params is None else env_params
    obs_space, act_space, network = build_actor_critic_agent(config, env, env_params, "A2C")
    return act_with(network, act_space, obs_space, config.normalize_observations)


__all__ = ["A2CConfig", "make_policy", "make_train"]
