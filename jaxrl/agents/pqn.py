"""PQN: parallelised Q-learning (Gallici et al. 2024, "Simplifying Deep Temporal Difference
Learning") as a pure :class:`~jaxrl.training.Trainer`.

One update = an epsilon-greedy rollout of ``rollout_len`` steps in each of ``num_envs``
envs (:func:`jaxrl.agents.rollout.rollout`, the on-policy agents' collector), Q(lambda)
targets over that rollout (:func:`jaxrl.returns.lambda_returns` with
``V(s'_t) = max_a Q(final_obs_t, a)``: truncated steps bootstrap from the observation
reached before the auto-reset, terminated ones do not), then ``update_epochs`` shuffled
passes of ``num_minibatches`` SGD steps on ``0.5 (Q(s_t, a_t) - G_t)^2``. No replay buffer
and no target network: LayerNorm in the Q-network keeps the bootstrapped regression stable
(the paper's Sec. 3). Epsilon falls linearly with env steps (held fixed within a rollout);
the optimizer is RAdam behind global-norm clipping with an optionally annealed rate, as in
the paper's code (purejaxql) and CleanRL's ``pqn.py``.

The carry is a :class:`PQNState`; the trained Q-network parameters are ``carry.params``
(``trainer.params(carry)``), which :func:`make_policy`'s ``act`` accepts in place of it.

    config = PQNConfig(total_timesteps=100_000)
    trainer = make_train(config, *envs.make("CartPole-v1"))
    carry, metrics = jax.jit(trainer)(jax.random.key(0))
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Discrete, Space
from jaxrl.agents.dqn import linear_schedule
from jaxrl.agents.off_policy import check_action_space
from jaxrl.agents.optim import apply_gradients
from jaxrl.agents.optim import make_optimizer as make_adam
from jaxrl.agents.rollout import (
    Trajectory,
    check_spaces,
    episode_return_mean,
    make_vec_env,
    reset,
    rollout,
)
from jaxrl.agents.spaces import encode_obs, encoded_obs_shape
from jaxrl.config import (
    check_choice,
    check_divisible,
    check_finite_fields,
    check_hidden_sizes,
    check_positive_int,
    check_range,
)
from jaxrl.nets import ACTIVATIONS, MLP, orthogonal, torso_for
from jaxrl.returns import lambda_returns
from jaxrl.training import Trainer


@dataclasses.dataclass(frozen=True)
class PQNConfig:
    """PQN hyperparameters. Defaults: the paper's CartPole settings (purejaxql's
    ``pqn_cartpole.yaml``: 32 envs x 64 steps, 4 epochs x 16 minibatches, 2 x 256 LayerNorm
    MLP, RAdam lr 1e-4 annealed, rewards x 0.1, lambda 0.95) except epsilon ``1 -> 0.05``
    over the first 20% of the steps (the paper's final epsilon is 0.2).

    Structural (shapes, Python values): ``num_envs, rollout_len, num_minibatches,
    update_epochs, total_timesteps, hidden_sizes, activation, layer_norm, anneal_lr,
    optimizer``. Numeric (may be traced in a sweep): ``learning_rate, gamma, q_lambda,
    start_e, end_e, exploration_fraction, reward_scaling, max_grad_norm``.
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
        check_finite_fields(self)
        for name in ("num_envs", "rollout_len", "num_minibatches", "update_epochs"):
            check_positive_int(name, getattr(self, name))
        check_positive_int("total_timesteps", self.total_timesteps)
        if self.total_timesteps < self.batch_size:
            raise ValueError(
                f"total_timesteps ({self.total_timesteps}) must be at least one update's "
                f"transitions, num_envs * rollout_len = {self.num_envs} * "
                f"{self.rollout_len} = {self.batch_size}"
            )
        check_divisible(
            "num_envs * rollout_len / num_minibatches",
            self.batch_size,
            self.num_minibatches,
            "transitions per update (num_envs * rollout_len)",
        )
        # (check_range skips traced sweep values; sweeps validate grid points concretely)
        check_range("learning_rate", self.learning_rate, 0.0, low_open=True)
        if self.max_grad_norm is not None:
            check_range("max_grad_norm", self.max_grad_norm, 0.0, low_open=True)
        check_range("reward_scaling", self.reward_scaling, 0.0, low_open=True)
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("q_lambda", self.q_lambda, 0.0, 1.0)
        check_range("start_e", self.start_e, 0.0, 1.0)
        check_range("end_e", self.end_e, 0.0, 1.0)
        check_range("exploration_fraction", self.exploration_fraction, 0.0, 1.0, low_open=True)
        check_choice("activation", self.activation, tuple(ACTIVATIONS))
        check_choice("optimizer", self.optimizer, ("radam", "adam"))
        for name in ("anneal_lr", "layer_norm"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        check_hidden_sizes("hidden_sizes", self.hidden_sizes)

    @property
    def batch_size(self) -> int:
        """Transitions per update: ``num_envs * rollout_len``."""
        return self.num_envs * self.rollout_len

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches

    @property
    def num_updates(self) -> int:
        return self.total_timesteps // self.batch_size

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
    obs_space, _ = check_spaces(env, env_params, "PQN")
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


@flax.struct.dataclass
class PQNState:
    """The carry of one run. Trained parameters: ``params``."""

    params: Any  # Q-network parameters
    opt_state: Any
    env_state: Any  # VecEnv state [N]
    obs: jax.Array  # [N, *obs] current encoded observations
    key: jax.Array
    update_step: jax.Array  # [] int32 updates done


class QBatch(NamedTuple):
    """Flattened training data of one update; every field is ``[B, ...]``, ``B = T * N``."""

    obs: jax.Array  # [B, *obs] encoded s_t
    action: jax.Array  # [B] int32 a_t
    target: jax.Array  # [B] Q(lambda) return G_t (scaled rewards)


def make_optimizer(config: PQNConfig) -> optax.GradientTransformation:
    """RAdam (or Adam) behind ``clip_by_global_norm(max_grad_norm)``; with ``anneal_lr`` the
    rate falls linearly per SGD step to 0 at the end of the run."""
    if config.anneal_lr:
        total = config.num_updates * config.sgd_steps_per_update

        def learning_rate(count: jax.Array) -> jax.Array:
            return config.learning_rate * (1.0 - count.astype(jnp.float32) / total)

    else:
        learning_rate = config.learning_rate
    if config.optimizer == "adam":
        return make_adam(learning_rate, config.max_grad_norm)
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
    qnet: PQNQNetwork, params: Any, traj: Trajectory, config: PQNConfig
) -> jax.Array:
    """Q(lambda) targets ``[T, N]`` of a rollout: :func:`~jaxrl.returns.lambda_returns` of
    the scaled rewards with ``V(s'_t) = max_a Q(final_obs_t, a)`` per env."""
    next_value = jnp.max(qnet.apply(params, traj.final_obs), axis=-1)  # [T, N]
    returns = jax.vmap(lambda_returns, in_axes=(1, 1, 1, 1, None, None), out_axes=1)
    target = returns(
        traj.reward * config.reward_scaling,
        next_value,
        traj.terminated,
        traj.truncated,
        config.gamma,
        config.q_lambda,
    )
    return jax.lax.stop_gradient(target)


def q_loss(params: Any, qnet: PQNQNetwork, batch: QBatch) -> tuple[jax.Array, dict[str, jax.Array]]:
    """``mean 0.5 (Q(s_t, a_t) - G_t)^2`` on a minibatch."""
    q = qnet.apply(params, batch.obs)  # [B, A]
    q_taken = jnp.take_along_axis(q, batch.action[:, None], axis=-1)[:, 0]
    loss = 0.5 * jnp.mean((q_taken - batch.target) ** 2)
    return loss, {"loss": loss, "q_mean": jnp.mean(q_taken)}


def sgd_epochs(
    key: jax.Array,
    params: Any,
    opt_state: Any,
    batch: Any,
    loss_fn: Callable[[Any, Any], tuple[jax.Array, dict[str, jax.Array]]],
    optimizer: optax.GradientTransformation,
    epochs: int,
    num_minibatches: int,
) -> tuple[Any, Any, dict[str, jax.Array]]:
    """``epochs`` passes over ``batch`` (leaves ``[B, ...]``), each a fresh permutation cut
    into ``num_minibatches`` gradient steps of ``loss_fn(params, minibatch)``; metrics
    averaged over all steps."""
    size = jax.tree.leaves(batch)[0].shape[0]
    grad_fn = jax.grad(loss_fn, has_aux=True)

    def minibatch_step(carry, minibatch):
        params, opt_state = carry
        grads, metrics = grad_fn(params, minibatch)
        return apply_gradients(optimizer, grads, opt_state, params), metrics

    def epoch(carry, key):
        perm = jax.random.permutation(key, size)
        shape = (num_minibatches, size // num_minibatches)
        minibatches = jax.tree.map(lambda x: x[perm].reshape(shape + x.shape[1:]), batch)
        return jax.lax.scan(minibatch_step, carry, minibatches)

    (params, opt_state), metrics = jax.lax.scan(
        epoch, (params, opt_state), jax.random.split(key, epochs)
    )
    return params, opt_state, jax.tree.map(jnp.mean, metrics)


# --------------------------------------------------------------------------- trainer


class _Context(NamedTuple):
    """Static pieces bound into :func:`init` / :func:`update` with ``functools.partial``."""

    config: PQNConfig
    qnet: PQNQNetwork
    optimizer: optax.GradientTransformation
    vec_env: Any
    env_params: Any


def init(ctx: _Context, key: jax.Array) -> PQNState:
    key_params, key_env, key_run = jax.random.split(key, 3)
    env_state, obs = reset(key_env, ctx.vec_env, ctx.env_params)
    params = ctx.qnet.init(key_params, obs[0])
    return PQNState(
        params=params,
        opt_state=ctx.optimizer.init(params),
        env_state=env_state,
        obs=obs,
        key=key_run,
        update_step=jnp.zeros((), jnp.int32),
    )


def update(ctx: _Context, state: PQNState) -> tuple[PQNState, dict[str, jax.Array]]:
    """One PQN iteration: epsilon-greedy rollout, Q(lambda) targets, minibatch epochs."""
    cfg = ctx.config
    key, key_rollout, key_sgd = jax.random.split(state.key, 3)
    env_steps = state.update_step * cfg.batch_size  # before this update
    epsilon = linear_schedule(
        cfg.start_e, cfg.end_e, cfg.exploration_fraction * cfg.total_timesteps, env_steps
    )

    def act(key: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        action = epsilon_greedy(key, ctx.qnet.apply(state.params, obs), epsilon)
        return action, jnp.zeros(action.shape, jnp.float32)

    env_state, obs, traj = rollout(
        key_rollout, ctx.vec_env, ctx.env_params, state.env_state, state.obs, act, cfg.rollout_len
    )
    target = q_lambda_targets(ctx.qnet, state.params, traj, cfg)
    batch = QBatch(traj.obs, traj.action.astype(jnp.int32), target)
    batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
    params, opt_state, metrics = sgd_epochs(
        key_sgd,
        state.params,
        state.opt_state,
        batch,
        lambda params, minibatch: q_loss(params, ctx.qnet, minibatch),
        ctx.optimizer,
        cfg.update_epochs,
        cfg.num_minibatches,
    )
    update_step = state.update_step + 1
    state = PQNState(params, opt_state, env_state, obs, key, update_step)
    metrics = {
        **metrics,
        "env_steps": update_step * cfg.batch_size,
        "episode_return": episode_return_mean(traj.episode_return, traj.done),
        "epsilon": jnp.asarray(epsilon, jnp.float32),
    }
    return state, metrics


def pqn_params(state: PQNState) -> Any:
    """``Trainer.params`` of PQN: the Q-network parameters."""
    return state.params


def make_train(config: PQNConfig, env: Environment, env_params: Any = None) -> Trainer:
    """PQN on the base env ``env`` (discrete actions; wrapped here with
    AutoReset/EpisodeStatistics/VecEnv)."""
    env_params = env.default_params if env_params is None else env_params
    qnet, _ = _network(config, env, env_params)
    ctx = _Context(
        config, qnet, make_optimizer(config), make_vec_env(env, config.num_envs), env_params
    )
    return Trainer(
        init=functools.partial(init, ctx),
        update=functools.partial(update, ctx),
        num_updates=config.num_updates,
        params=pqn_params,
    )


def make_policy(
    config: PQNConfig, env: Environment, env_params: Any = None
) -> Callable[[Any, jax.Array, jax.Array | None], jax.Array]:
    """``act(carry_or_params, obs, key=None) -> action``: greedy when ``key`` is None, else
    epsilon-greedy with ``end_e``. ``obs`` is a raw observation, batched or not; pass the
    :class:`PQNState` or its ``params``."""
    env_params = env.default_params if env_params is None else env_params
    qnet, obs_space = _network(config, env, env_params)

    def act(carry_or_params: Any, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        params = (
            carry_or_params.params if isinstance(carry_or_params, PQNState) else carry_or_params
        )
        q = qnet.apply(params, encode_obs(obs_space, obs))
        if key is None:
            return jnp.argmax(q, axis=-1).astype(jnp.int32)
        return epsilon_greedy(key, q, config.end_e)

    return act


__all__ = [
    "PQNConfig",
    "PQNQNetwork",
    "PQNState",
    "QBatch",
    "epsilon_greedy",
    "make_optimizer",
    "make_policy",
    "make_train",
    "pqn_params",
    "q_lambda_targets",
    "q_loss",
    "sgd_epochs",
]
