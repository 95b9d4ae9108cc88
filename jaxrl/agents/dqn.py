"""DQN (Mnih et al., 2015) with optional double-DQN targets (van Hasselt et al., 2016).

On-device replay buffer, linear epsilon schedule, a target network refreshed every
``target_update_period`` gradient updates by Polyak averaging with ``tau`` (``tau = 1``: the
hard copy of the paper), Huber or MSE TD loss, ``num_envs`` vectorised envs. The loop is
:mod:`jaxrl.agents.off_policy`; defaults follow CleanRL's ``dqn.py`` for CartPole.

The trained Q-network parameters are ``carry.learner.params`` (a :class:`DQNState`).

    config = DQNConfig(total_timesteps=100_000)
    trainer = make_train(config, *envs.make("CartPole-v1"))
    carry, metrics = jax.jit(trainer)(jax.random.key(0))
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Discrete
from jaxrl.agents.exploration import epsilon_greedy
from jaxrl.agents.off_policy import (
    OffPolicyAgent,
    OffPolicyConfig,
    make_off_policy_policy,
    make_off_policy_train,
)
from jaxrl.agents.optim import apply_gradients, make_optimizer
from jaxrl.agents.spaces import check_action_space, obs_shape
from jaxrl.algorithms import Act
from jaxrl.config import check_choice, check_positive_int, check_range, document_fields
from jaxrl.nets.qnets import DiscreteQNetwork
from jaxrl.replay import Transition
from jaxrl.targets import bootstrap_target, periodic_update
from jaxrl.training import Metrics, Trainer


@document_fields
@dataclasses.dataclass(frozen=True)
class DQNConfig(OffPolicyConfig):
    """DQN settings."""

    total_timesteps: int = 500_000
    learning_rate: float = 2.5e-4
    tau: float = 1.0
    target_update_period: int = 50  # gradient updates between target updates
    batch_size: int = 128
    buffer_size: int = 10_000
    learning_starts: int = 10_000
    train_frequency: int = 10
    start_e: float = 1.0
    end_e: float = 0.05
    exploration_fraction: float = 0.5  # of total_timesteps to anneal epsilon over
    double_dqn: bool = False
    loss: str = "mse"  # "mse" (CleanRL) or "huber" (Nature DQN)
    hidden_sizes: tuple[int, ...] = (120, 84)

    def __post_init__(self):
        super().__post_init__()
        check_positive_int("target_update_period", self.target_update_period)
        check_range("start_e", self.start_e, 0.0, 1.0)
        check_range("end_e", self.end_e, 0.0, 1.0)
        check_range("exploration_fraction", self.exploration_fraction, 0.0, 1.0, low_open=True)
        check_choice("loss", self.loss, ("mse", "huber"))
        if not isinstance(self.double_dqn, bool):
            raise ValueError(f"double_dqn must be a bool, got {self.double_dqn!r}")


@flax.struct.dataclass
class DQNState:
    params: Any  # online Q-network
    target_params: Any
    opt_state: Any
    step: jax.Array  # [] int32 gradient updates done


# --------------------------------------------------------------------------- math


def linear_schedule(
    start: jax.Array | float, end: jax.Array | float, duration: jax.Array | float, t: jax.Array
) -> jax.Array:
    """``start -> end`` linearly over ``duration`` steps, then ``end`` (CleanRL's schedule)."""
    frac = jnp.clip(t / jnp.maximum(duration, 1.0), 0.0, 1.0)
    return start + frac * (end - start)


def q_learning_target(
    r_t: jax.Array, terminated_t: jax.Array, q_t: jax.Array, gamma: jax.Array | float
) -> jax.Array:
    """``r_t + gamma (1 - terminated_t) max_a q_t[a]`` for one transition; ``q_t: [A]``
    from the target network at the next observation."""
    return bootstrap_target(r_t, terminated_t, jnp.max(q_t, axis=-1), gamma)


def double_q_learning_target(
    r_t: jax.Array,
    terminated_t: jax.Array,
    q_t_target: jax.Array,
    q_t_online: jax.Array,
    gamma: jax.Array | float,
) -> jax.Array:
    """``r_t + gamma (1 - terminated_t) q_t_target[argmax_a q_t_online[a]]`` (double DQN);
    ``q_t_*: [A]`` at the next observation."""
    a_star = jnp.argmax(q_t_online, axis=-1)
    v_t = jnp.take_along_axis(q_t_target, a_star[..., None], axis=-1)[..., 0]
    return bootstrap_target(r_t, terminated_t, v_t, gamma)


def td_loss(td: jax.Array, kind: str) -> jax.Array:
    """Mean of ``td^2`` (``"mse"``) or of ``optax.huber_loss(td, 1)`` (``"huber"``)."""
    if kind == "huber":
        return jnp.mean(optax.huber_loss(td, delta=1.0))
    return jnp.mean(td**2)


# --------------------------------------------------------------------------- agent


def _network(config: DQNConfig, env: Environment, env_params: Any) -> DiscreteQNetwork:
    """The Q-network of ``make_train`` and ``make_policy`` (built in one place)."""
    space = check_action_space(env, env_params, "DQN", Discrete)
    return DiscreteQNetwork(
        num_actions=space.n,
        obs_shape=obs_shape(env, env_params),
        hidden=config.hidden_sizes,
        activation=config.activation,
    )


def _init(
    qnet: DiscreteQNetwork, optimizer: optax.GradientTransformation, key: jax.Array
) -> DQNState:
    params = qnet.init(key, jnp.zeros(qnet.obs_shape, jnp.float32))
    return DQNState(params, params, optimizer.init(params), jnp.zeros((), jnp.int32))


def _explore(
    config: DQNConfig,
    qnet: DiscreteQNetwork,
    state: DQNState,
    obs: jax.Array,
    key: jax.Array,
    env_steps: jax.Array,
) -> tuple[jax.Array, Metrics]:
    """Epsilon-greedy actions ``[N]`` with the linearly annealed epsilon."""
    eps = linear_schedule(
        config.start_e,
        config.end_e,
        config.exploration_fraction * config.total_timesteps,
        env_steps,
    )
    return epsilon_greedy(key, qnet.apply(state.params, obs), eps), {"epsilon": eps}


def _learn(
    config: DQNConfig,
    qnet: DiscreteQNetwork,
    optimizer: optax.GradientTransformation,
    state: DQNState,
    batch: Transition,
    key: jax.Array,
) -> tuple[DQNState, Metrics]:
    del key
    q_next_target = qnet.apply(state.target_params, batch.next_obs)  # [B, A]
    if config.double_dqn:
        q_next_online = qnet.apply(state.params, batch.next_obs)
        target = jax.vmap(double_q_learning_target, in_axes=(0, 0, 0, 0, None))(
            batch.reward, batch.terminated, q_next_target, q_next_online, config.gamma
        )
    else:
        target = jax.vmap(q_learning_target, in_axes=(0, 0, 0, None))(
            batch.reward, batch.terminated, q_next_target, config.gamma
        )
    target = jax.lax.stop_gradient(target)

    def loss_fn(params: Any) -> tuple[jax.Array, jax.Array]:
        q = qnet.apply(params, batch.obs)  # [B, A]
        q_taken = jnp.take_along_axis(q, batch.action[:, None].astype(jnp.int32), axis=-1)[:, 0]
        return td_loss(q_taken - target, config.loss), q_taken

    (loss, q_taken), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
    params, opt_state = apply_gradients(optimizer, grads, state.opt_state, state.params)
    step = state.step + 1
    target_params = periodic_update(
        state.target_params, params, step, config.target_update_period, config.tau
    )
    new_state = DQNState(params, target_params, opt_state, step)
    return new_state, {"loss": loss, "q_mean": jnp.mean(q_taken)}


def make_train(config: DQNConfig, env: Environment, env_params: Any) -> Trainer:
    """DQN trainer on the base env ``env`` (discrete actions); see :mod:`off_policy`."""
    return make_off_policy_train(
        config, env, env_params, functools.partial(_agent, env=env, env_params=env_params)
    )


def _agent(config: DQNConfig, env: Environment, env_params: Any) -> OffPolicyAgent:
    """DQN's agent for ``config`` (built inside the program from the config it receives)."""
    qnet = _network(config, env, env_params)
    optimizer = make_optimizer(config.learning_rate, config.max_grad_norm)
    return OffPolicyAgent(
        init=functools.partial(_init, qnet, optimizer),
        explore=functools.partial(_explore, config, qnet),
        learn=functools.partial(_learn, config, qnet, optimizer),
        params=_params,
    )


def _params(state: DQNState) -> Any:
    """The trainable parameters: the online Q-network's."""
    return state.params


def _select(
    config: DQNConfig,
    qnet: DiscreteQNetwork,
    params: Any,
    obs: jax.Array,
    key: jax.Array | None,
) -> jax.Array:
    q = qnet.apply(params, obs)
    if key is None:
        return jnp.argmax(q, axis=-1).astype(jnp.int32)
    return epsilon_greedy(key, q, config.end_e)


def make_policy(config: DQNConfig, env: Environment, env_params: Any) -> Act:
    """``act(carry_or_params, obs, key=None)``: greedy when ``key`` is None, else
    epsilon-greedy with ``end_e``. Params: ``Trainer.params(carry)`` = ``carry.learner.params``."""
    qnet = _network(config, env, env_params)
    select = functools.partial(_select, config, qnet)
    return make_off_policy_policy(config, env, env_params, _params, select)


__all__ = [
    "DQNConfig",
    "DQNState",
    "double_q_learning_target",
    "linear_schedule",
    "make_policy",
    "make_train",
    "q_learning_target",
    "td_loss",
]
