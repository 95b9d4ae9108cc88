"""PQN: parallelised Q-learning (Gallici et al. 2024, "Simplifying Deep Temporal Difference
Learning") as a pure :class:`~jaxrl.training.Trainer`.

One update = an epsilon-greedy rollout of ``rollout_len`` steps in each of ``num_envs``
envs (the shared on-policy loop of :mod:`jaxrl.agents.on_policy`), Q(lambda)
targets over that rollout (:func:`jaxrl.returns.lambda_returns` with
``V(s'_t) = max_a Q(final_obs_t, a)``: truncated steps bootstrap from the observation
reached before the auto-reset, terminated ones do not), then ``update_epochs`` shuffled
passes of ``num_minibatches`` SGD steps on ``0.5 (Q(s_t, a_t) - G_t)^2``. No replay buffer
and no target network: LayerNorm in the Q-network keeps the bootstrapped regression stable
(the paper's Sec. 3). Epsilon falls linearly with env steps (held fixed within a rollout);
the optimizer is RAdam behind global-norm clipping with an optionally annealed rate, as in
the paper's code (purejaxql) and CleanRL's ``pqn.py``.

The carry is a :class:`PQNState` (the on-policy agents' :class:`~jaxrl.agents.on_policy.
OnPolicyState`); the trained Q-network parameters are ``carry.params``
(``trainer.params(carry)``), which :func:`make_policy`'s ``act`` accepts in place of it.

    env, env_params = envs.make("CartPole-v1")
    config = PQNConfig(total_timesteps=100_000)
    carry, metrics = jax.jit(make_train(config, env, env_params))(jax.random.key(0))
    action = make_policy(config, env, env_params)(carry, env.reset(jax.random.key(1))[0])
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Discrete, Space
from jaxrl.agents import on_policy
from jaxrl.agents.dqn import linear_schedule
from jaxrl.agents.optim import make_optimizer
from jaxrl.agents.spaces import check_action_space, encoded_obs_shape
from jaxrl.algorithms import Act
from jaxrl.config import check_choice, check_divisible, check_range, document_fields
from jaxrl.nets import MLP, orthogonal, torso_for
from jaxrl.training import Metrics, Trainer


@document_fields
@dataclasses.dataclass(frozen=True)
class PQNConfig(on_policy.RolloutBudget):
    """PQN hyperparameters. Defaults: the paper's CartPole settings (purejaxql's
    ``pqn_cartpole.yaml``: 32 envs x 64 steps, 4 epochs x 16 minibatches, 2 x 256 LayerNorm
    MLP, RAdam lr 1e-4 annealed, rewards x 0.1, lambda 0.95) except epsilon ``1 -> 0.05``
    over the first 20% of the steps (the paper's final epsilon is 0.2).
    """

    num_envs: int = 32
    rollout_len: int = 64  # steps per env per update
    num_minibatches: int = 16  # per epoch
    update_epochs: int = 4
    total_timesteps: int = 500_000
    learning_rate: float = 1e-4
    anneal_lr: bool = True  # linear decay to 0 over the run
    optimizer: str = "radam"  # "radam" (the paper) or "adam"
    max_grad_norm: float | None = 10.0  # global-norm clipping (None: off)
    gamma: float = 0.99
    q_lambda: float = 0.95  # lambda of the Q(lambda) targets (0: one-step Q-learning)
    start_e: float = 1.0
    end_e: float = 0.05
    exploration_fraction: float = 0.2  # of total_timesteps to anneal epsilon over
    reward_scaling: float = 0.1  # rewards are multiplied by this for learning
    hidden_sizes: tuple[int, ...] = (256, 256)
    activation: str = "relu"
    layer_norm: bool = True  # LayerNorm after every hidden Dense layer (the paper's)

    def __post_init__(self):
        positive_ints = ("num_envs", "rollout_len", "num_minibatches", "update_epochs")
        on_policy.check_common_fields(self, positive_ints + ("total_timesteps",))
        self.check_budget(f"num_envs * rollout_len = {self.num_envs} * {self.rollout_len}")
        check_divisible(
            "num_envs * rollout_len / num_minibatches",
            self.batch_size,
            self.num_minibatches,
            "transitions per update (num_envs * rollout_len)",
        )
        if self.max_grad_norm is not None:
            check_range("max_grad_norm", self.max_grad_norm, 0.0, low_open=True)
        check_range("reward_scaling", self.reward_scaling, 0.0, low_open=True)
        check_range("q_lambda", self.q_lambda, 0.0, 1.0)
        check_range("start_e", self.start_e, 0.0, 1.0)
        check_range("end_e", self.end_e, 0.0, 1.0)
        check_range("exploration_fraction", self.exploration_fraction, 0.0, 1.0, low_open=True)
        check_choice("optimizer", self.optimizer, ("radam", "adam"))
        for name in ("anneal_lr", "layer_norm"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")

    @property
    def rollout_length(self) -> int:
        """Steps per env per update (``rollout_len``)."""
        return self.rollout_len

    @property
    def sgd_steps_per_update(self) -> int:
        return self.update_epochs * self.num_minibatches


# --------------------------------------------------------------------------- network


class PQNQNetwork(nn.Module):
    """``obs [..., *obs_shape] -> Q [..., num_actions]``: an :class:`~jaxrl.nets.MLP` with
    LayerNorm after each hidden layer (``layer_norm``) for vector observations, the shared
    CNN torso for images, then a linear head."""

    num_actions: int
    obs_shape: tuple[int, ...]
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    layer_norm: bool = True

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        if len(self.obs_shape) <= 1:
            torso = MLP(tuple(self.hidden), self.activation, layer_norm=self.layer_norm)
        else:
            torso = torso_for(self.obs_shape, self.hidden, self.activation)
        return nn.Dense(self.num_actions, kernel_init=orthogonal(1.0))(torso(obs))


def _network(config: PQNConfig, env: Environment, env_params: Any) -> tuple[PQNQNetwork, Space]:
    """The Q-network and the observation space; ``ValueError`` for unsupported envs."""
    obs_space, _ = on_policy.check_spaces(env, env_params, "PQN")
    space = check_action_space(env, env_params, "PQN", Discrete)
    qnet = PQNQNetwork(
        num_actions=int(space.n),
        obs_shape=encoded_obs_shape(obs_space),
        hidden=config.hidden_sizes,
        activation=config.activation,
        layer_norm=config.layer_norm,
    )
    return qnet, obs_space


# --------------------------------------------------------------------------- state

# The carry of one run. Trained parameters: ``params`` (Q-network parameters).
PQNState = on_policy.OnPolicyState


class QBatch(NamedTuple):
    """Flattened training data of one update; every field is ``[B, ...]``, ``B = T * N``."""

    obs: jax.Array  # [B, *obs] encoded s_t
    action: jax.Array  # [B] int32 a_t
    target: jax.Array  # [B] Q(lambda) return G_t (scaled rewards)


def pqn_optimizer(config: PQNConfig) -> optax.GradientTransformation:
    """RAdam (or Adam: :func:`~jaxrl.agents.optim.make_optimizer`) behind
    ``clip_by_global_norm(max_grad_norm)``; with ``anneal_lr`` the rate falls linearly per SGD
    step to 0 at the end of the run."""
    if config.anneal_lr:
        total = config.num_updates * config.sgd_steps_per_update

        def learning_rate(count: jax.Array) -> jax.Array:
            return config.learning_rate * (1.0 - count.astype(jnp.float32) / total)

    else:
        learning_rate = config.learning_rate
    if config.optimizer == "adam":
        return make_optimizer(learning_rate, config.max_grad_norm)
    radam = optax.radam(learning_rate)
    if config.max_grad_norm is None:
        return radam
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), radam)


# --------------------------------------------------------------------------- pieces


def epsilon_greedy(key: jax.Array, q: jax.Array, epsilon: jax.Array | float) -> jax.Array:
    """``argmax_a q`` with probability ``1 - epsilon``, else a uniform action; ``q [..., A]
    -> [...]`` int32."""
    key_explore, key_action = jax.random.split(key)
    greedy = jnp.argmax(q, axis=-1).astype(jnp.int32)
    random = jax.random.randint(key_action, greedy.shape, 0, q.shape[-1], jnp.int32)
    return jnp.where(jax.random.uniform(key_explore, greedy.shape) < epsilon, random, greedy)


def q_lambda_targets(
    qnet: PQNQNetwork, params: Any, traj: on_policy.Trajectory, config: PQNConfig
) -> jax.Array:
    """Q(lambda) targets ``[T, N]`` of a rollout: :func:`~jaxrl.returns.lambda_returns` of
    the scaled rewards with ``V(s'_t) = max_a Q(final_obs_t, a)`` per env."""
    next_value = jnp.max(qnet.apply(params, traj.final_obs), axis=-1)  # [T, N]
    target = on_policy.lambda_targets(
        traj.reward * config.reward_scaling,
        next_value,
        traj.terminated,
        traj.truncated,
        config.gamma,
        config.q_lambda,
    )
    return jax.lax.stop_gradient(target)


def q_loss(params: Any, qnet: PQNQNetwork, batch: QBatch) -> tuple[jax.Array, Metrics]:
    """``mean 0.5 (Q(s_t, a_t) - G_t)^2`` on a minibatch."""
    q = qnet.apply(params, batch.obs)  # [B, A]
    q_taken = jnp.take_along_axis(q, batch.action[:, None], axis=-1)[:, 0]
    loss = 0.5 * jnp.mean((q_taken - batch.target) ** 2)
    return loss, {"loss": loss, "q_mean": jnp.mean(q_taken)}


# --------------------------------------------------------------------------- the agent


def _behaviour(
    qnet: PQNQNetwork, config: PQNConfig, state: PQNState
) -> tuple[Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]], Metrics]:
    """Epsilon-greedy acting; epsilon falls linearly with the env steps before this update."""
    env_steps = state.update_step * config.batch_size
    epsilon = linear_schedule(
        config.start_e,
        config.end_e,
        config.exploration_fraction * config.total_timesteps,
        env_steps,
    )

    def act(key: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        action = epsilon_greedy(key, qnet.apply(state.params, obs), epsilon)
        return action, jnp.zeros(action.shape, jnp.float32)

    return act, {"epsilon": jnp.asarray(epsilon, jnp.float32)}


def q_batch(
    qnet: PQNQNetwork, config: PQNConfig, params: Any, traj: on_policy.Trajectory
) -> QBatch:
    """The flattened :class:`QBatch` ``[T * N]`` of a rollout ``[T, N]`` with its Q(lambda)
    targets."""
    target = q_lambda_targets(qnet, params, traj, config)
    return on_policy.flatten_steps(QBatch(traj.obs, traj.action.astype(jnp.int32), target))


def _select(
    qnet: PQNQNetwork, end_e: float, params: Any, obs: jax.Array, key: jax.Array | None
) -> jax.Array:
    q = qnet.apply(params, obs)
    if key is None:
        return jnp.argmax(q, axis=-1).astype(jnp.int32)
    return epsilon_greedy(key, q, end_e)


def pqn_agent(config: PQNConfig, env: Environment, env_params: Any) -> on_policy.OnPolicyAgent:
    """PQN's :class:`~jaxrl.agents.on_policy.OnPolicyAgent`."""
    qnet, _ = _network(config, env, env_params)
    optimizer = pqn_optimizer(config)
    update = functools.partial(  # the minibatch epochs of q_loss
        on_policy.sgd_epochs,
        loss_fn=lambda params, minibatch: q_loss(params, qnet, minibatch),
        optimizer=optimizer,
        epochs=config.update_epochs,
        num_minibatches=config.num_minibatches,
    )
    return on_policy.OnPolicyAgent(
        init=functools.partial(on_policy.init_on_policy_state, qnet, optimizer, None),
        behaviour=functools.partial(_behaviour, qnet, config),
        learn=functools.partial(
            on_policy.learn_from_batch, functools.partial(q_batch, qnet, config), update
        ),
        select=functools.partial(_select, qnet, config.end_e),
        config=config,
    )


def make_train(config: PQNConfig, env: Environment, env_params: Any = None) -> Trainer:
    """PQN on the base env ``env`` (wrapped here with AutoReset/EpisodeStatistics/VecEnv):
    :func:`~jaxrl.agents.on_policy.make_on_policy_train` of :func:`pqn_agent`."""
    return on_policy.make_on_policy_train(pqn_agent, config, env, env_params)


def make_policy(config: PQNConfig, env: Environment, env_params: Any = None) -> Act:
    """``act(carry_or_params, obs, key=None) -> action`` of PQN: greedy when ``key`` is None,
    else epsilon-greedy with ``end_e``. ``obs`` is a raw observation, batched or not; pass the
    :class:`PQNState` or its ``params``."""
    return on_policy.make_on_policy_policy(pqn_agent, config, env, env_params)


__all__ = [
    "PQNConfig",
    "PQNQNetwork",
    "PQNState",
    "QBatch",
    "epsilon_greedy",
    "make_policy",
    "make_train",
    "pqn_agent",
    "pqn_optimizer",
    "q_batch",
    "q_lambda_targets",
    "q_loss",
]
