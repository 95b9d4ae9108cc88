"""The actor-critic agent of A2C and PPO on the shared loop (:mod:`.loop`).

:func:`actor_critic_agent` builds the :class:`~jaxrl.agents.on_policy.loop.OnPolicyAgent`
both learners run: separate policy and value networks (:func:`build_actor_critic`), the
policy's samples as the behaviour, and a ``learn`` that evaluates ``V(s_t)`` and
``V(s'_t)``, computes GAE (:func:`gae_batch`) and hands the flattened :class:`Batch` to the
learner's update rule (PPO: minibatch epochs of the clipped surrogate; A2C: one step of the
vanilla policy gradient), both of :func:`actor_critic_loss` with their own policy and value
terms. Configs share :func:`check_actor_critic_config` and the
optimizer :func:`actor_critic_optimizer`.

With ``policy_distribution="tanh_normal"`` (PPO) the policy is brax's
:class:`~jaxrl.nets.SoftplusTanhNormal`: the trajectory and the batch hold the pre-tanh
sample ``u``, the env gets ``tanh(u)`` (the agent's ``postprocess``), and every minibatch
step gets its own key for the sampled entropy estimate.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Space
from jaxrl.agents.on_policy.advantages import gae
from jaxrl.agents.on_policy.config import (
    RolloutBudget,
    check_common_fields,
    check_init_log_std,
    check_policy_env,
    policy_distribution,
)
from jaxrl.agents.on_policy.loop import (
    OnPolicyAgent,
    OnPolicyState,
    init_on_policy_state,
    learn_from_batch,
)
from jaxrl.agents.on_policy.rollout import Trajectory, flatten_steps
from jaxrl.agents.on_policy.sgd import gradient_step, sgd_epochs
from jaxrl.agents.optim import make_optimizer
from jaxrl.agents.spaces import encoded_obs_shape
from jaxrl.config import check_range, document_fields
from jaxrl.losses import normalize_advantages, value_loss
from jaxrl.nets import ActorCritic, actor_critic_for
from jaxrl.training import Metrics


class Batch(NamedTuple):
    """Flattened actor-critic training data; every field is ``[B, ...]`` with ``B = T * N``."""

    obs: jax.Array  # [B, *obs] as the policy saw it (normalised if enabled)
    action: jax.Array  # [B, *act]
    log_prob: jax.Array  # [B] behaviour log-probabilities
    value: jax.Array  # [B] V(s_t) at collection time
    advantage: jax.Array  # [B] GAE
    target: jax.Array  # [B] value targets (lambda-returns) = advantage + value


# (log_prob [B], advantage [B], batch, config) -> (policy loss [], extra metrics)
PolicyTerm = Callable[[jax.Array, jax.Array, Batch, Any], tuple[jax.Array, Metrics]]
# (value [B], batch, config) -> value loss []
ValueTerm = Callable[[jax.Array, Batch, Any], jax.Array]
# (params, network, batch, config[, key]) -> (loss [], metrics); the key (of the sampled
# entropy estimate) is passed only when the config's policy_distribution is "tanh_normal".
Loss = Callable[..., tuple[jax.Array, Metrics]]
# (key, params, opt_state, batch, network, optimizer, config) -> (params, opt_state, metrics)
UpdateRule = Callable[..., tuple[Any, Any, Metrics]]


# --------------------------------------------------------------------------- configs


def check_actor_critic_config(config: Any) -> None:
    """``__post_init__`` checks of the fields A2C and PPO configs share (run first)."""
    check_common_fields(config, ("num_envs", "unroll_length", "total_timesteps"))
    check_range("gae_lambda", config.gae_lambda, 0.0, 1.0)
    check_range("ent_coef", config.ent_coef, 0.0)
    check_range("vf_coef", config.vf_coef, 0.0)
    check_range("max_grad_norm", config.max_grad_norm, 0.0, low_open=True)
    check_range("reward_scaling", config.reward_scaling, 0.0, low_open=True)
    if config.pmean_axis is not None and not isinstance(config.pmean_axis, str):
        raise ValueError(f"pmean_axis must be None or an axis name, got {config.pmean_axis!r}")
    check_init_log_std(config)


@document_fields
@dataclasses.dataclass(frozen=True)
class ActorCriticConfig(RolloutBudget):
    """The hyperparameters A2C and PPO share, with A2C's defaults (:class:`~jaxrl.agents.a2c.
    A2CConfig` adds none; :class:`~jaxrl.agents.ppo.PPOConfig` sets its own defaults of the
    first four fields, ``anneal_lr`` and ``normalize_advantages``, and adds its fields after
    these). Checked by :func:`check_actor_critic_config`; one update is ``rollout_length``
    steps in each of ``num_envs`` envs."""

    num_envs: int = 16
    unroll_length: int = 8  # steps per env per update
    total_timesteps: int = 200_000  # per replica when pmean_axis is set
    learning_rate: float = 5e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scaling: float = 1.0  # rewards are multiplied by this for learning
    normalize_observations: bool = False
    hidden_sizes: tuple[int, ...] = (64, 64)  # policy and value torsos (separate)
    activation: str = "tanh"
    anneal_lr: bool = False  # linear decay to 0 over the run
    normalize_advantages: bool = False  # over the whole batch
    init_log_std: float | None = None  # Gaussian policies only (default 0.0)
    pmean_axis: str | None = None  # data-parallel axis name (see jaxrl.agents.ppo)

    def __post_init__(self):
        check_actor_critic_config(self)

    @property
    def rollout_length(self) -> int:
        """Steps per env per update."""
        return self.unroll_length


def build_actor_critic(config: Any, obs_space: Space, act_space: Space) -> ActorCritic:
    """Separate policy / value MLPs (or CNNs) of ``config.hidden_sizes``."""
    init_log_std = 0.0 if config.init_log_std is None else config.init_log_std
    return actor_critic_for(
        act_space,
        encoded_obs_shape(obs_space),
        config.hidden_sizes,
        config.activation,
        init_log_std,
        policy_distribution(config),
    )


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


# --------------------------------------------------------------------------- losses, rules


def actor_critic_loss(
    policy_term: PolicyTerm,
    value_term: ValueTerm,
    params: Any,
    network: nn.Module,
    batch: Batch,
    config: Any,
    key: jax.Array | None = None,
) -> tuple[jax.Array, Metrics]:
    """``policy_term + vf_coef * value_term - ent_coef * mean entropy`` on a (mini)batch
    ``[B]``; advantages are standardised first with ``config.normalize_advantages``. ``key``
    draws the sample of a sampled entropy estimate (tanh-normal policies; exact entropies
    ignore it)."""
    dist, value = network.apply(params, batch.obs)
    log_prob = dist.log_prob(batch.action)
    advantage = batch.advantage
    if config.normalize_advantages:
        advantage = normalize_advantages(advantage, axis_name=config.pmean_axis)
    pg_loss, aux = policy_term(log_prob, advantage, batch, config)
    v_loss = value_term(value, batch, config)
    entropy = jnp.mean(dist.entropy(key))
    loss = pg_loss + config.vf_coef * v_loss - config.ent_coef * entropy
    return loss, {"policy_loss": pg_loss, "value_loss": v_loss, "entropy": entropy, **aux}


def squared_value_term(value: jax.Array, batch: Batch, config: Any) -> jax.Array:
    """``0.5 mean((V(s_t) - G^lambda_t)^2)``."""
    del config
    return value_loss(value, batch.target)


def sgd_rule(loss: Loss, minibatches: bool = True) -> UpdateRule:
    """The update rule of ``loss``: ``config.update_epochs`` shuffled passes of
    ``config.num_minibatches`` gradient steps each (PPO), or with ``minibatches=False`` one
    gradient step on the whole batch in its order (A2C). Gradients are averaged over
    ``config.pmean_axis``. With ``policy_distribution="tanh_normal"`` each step's
    ``loss`` also gets a key (split from ``key``; other configs' keys are used as before)."""

    def rule(
        key: jax.Array,
        params: Any,
        opt_state: Any,
        batch: Batch,
        network: nn.Module,
        optimizer: optax.GradientTransformation,
        config: Any,
    ) -> tuple[Any, Any, Metrics]:
        keyed = policy_distribution(config) == "tanh_normal"

        def loss_fn(params: Any, data: Any) -> tuple[jax.Array, Metrics]:
            if not keyed:
                return loss(params, network, data, config)
            minibatch, loss_key = data
            return loss(params, network, minibatch, config, loss_key)

        axis = config.pmean_axis
        if not minibatches:
            data = (batch, key) if keyed else batch
            return gradient_step(loss_fn, optimizer, params, opt_state, data, axis)
        return sgd_epochs(
            key,
            params,
            opt_state,
            batch,
            loss_fn,
            optimizer,
            epochs=config.update_epochs,
            num_minibatches=config.num_minibatches,
            axis_name=axis,
            minibatch_keys=keyed,
        )

    return rule


# --------------------------------------------------------------------------- the agent


def _policy(network: nn.Module, params: Any, obs: jax.Array) -> Any:
    return network.apply(params, obs, method=lambda m, o: m.policy(o))


def _value(network: nn.Module, params: Any, obs: jax.Array) -> jax.Array:
    return network.apply(params, obs, method=lambda m, o: m.value(o))


def gae_batch(network: nn.Module, config: Any, params: Any, traj: Trajectory) -> Batch:
    """The flattened :class:`Batch` ``[T * N]`` of a (normalised) trajectory ``[T, N]``:
    ``V(s_t)``, ``V(s'_t)`` of ``final_obs``, GAE of the scaled rewards and its targets."""
    value = _value(network, params, traj.obs)  # [T, N]
    next_value = _value(network, params, traj.final_obs)  # [T, N]
    advantage = gae(
        traj.reward * config.reward_scaling,
        value,
        next_value,
        traj.terminated,
        traj.truncated,
        config.gamma,
        config.gae_lambda,
    )
    batch = Batch(traj.obs, traj.action, traj.log_prob, value, advantage, advantage + value)
    return flatten_steps(batch)


def _behaviour(network: nn.Module, state: OnPolicyState) -> tuple[Callable, Metrics]:
    def act(key: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        return _policy(network, state.params, obs).sample_and_log_prob(key)

    return act, {}


def _select(network: nn.Module, params: Any, obs: jax.Array, key: jax.Array | None) -> jax.Array:
    dist = _policy(network, params, obs)
    return dist.mode() if key is None else dist.postprocess(dist.sample(key))


def actor_critic_agent(
    config: Any,
    env: Environment,
    env_params: Any,
    name: str,
    rule: UpdateRule,
) -> OnPolicyAgent:
    """A2C/PPO's agent: ``rule`` updates the parameters on each GAE :class:`Batch` with the
    optimizer of :func:`actor_critic_optimizer` (``config.update_epochs *
    config.num_minibatches`` steps per update)."""
    obs_space, act_space = check_policy_env(config, env, env_params, name)
    network = build_actor_critic(config, obs_space, act_space)
    optimizer = actor_critic_optimizer(config, config.num_minibatches * config.update_epochs)
    update = functools.partial(rule, network=network, optimizer=optimizer, config=config)
    return OnPolicyAgent(
        init=functools.partial(init_on_policy_state, network, optimizer, config.pmean_axis),
        behaviour=functools.partial(_behaviour, network),
        learn=functools.partial(
            learn_from_batch, functools.partial(gae_batch, network, config), update
        ),
        select=functools.partial(_select, network),
        postprocess=network.policy.distribution.postprocess,
        config=config,
        normalize_observations=config.normalize_observations,
        axis_name=config.pmean_axis,
    )


__all__ = [
    "ActorCriticConfig",
    "Batch",
    "Loss",
    "PolicyTerm",
    "UpdateRule",
    "ValueTerm",
    "actor_critic_agent",
    "actor_critic_loss",
    "actor_critic_optimizer",
    "build_actor_critic",
    "check_actor_critic_config",
    "gae_batch",
    "sgd_rule",
    "squared_value_term",
]
