"""The continuous-control core of the off-policy actor-critic agents (DDPG, TD3, SAC):
networks, initialisation, critic step, and their trainer and policy.

Each trains an actor (:class:`~jaxrl.nets.qnets.DeterministicActor` or
:class:`~jaxrl.nets.qnets.GaussianActor`, actions in ``[-1, 1]``) and ``num_critics``
Q-functions stacked in one :class:`~jaxrl.nets.qnets.CriticEnsemble`, each with its own Adam
(:func:`~jaxrl.agents.optim.make_optimizer`). The critics regress onto a fixed TD target by
:func:`critic_update`; the agents differ in the target, the actor loss and the schedules.
Each acts through one ``select(params, obs, key)`` (:data:`Select`): greedy without a key,
exploring with one, both in training (:func:`make_continuous_train`) and evaluation
(:func:`make_continuous_policy`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Box
from jaxrl.agents.off_policy.config import OffPolicyConfig
from jaxrl.agents.off_policy.loop import OffPolicyAgent, make_off_policy_train
from jaxrl.agents.off_policy.policy import make_off_policy_policy
from jaxrl.agents.optim import apply_gradients, make_optimizer
from jaxrl.agents.spaces import check_action_space, obs_shape
from jaxrl.algorithms import Act
from jaxrl.nets.qnets import CriticEnsemble
from jaxrl.replay import Transition
from jaxrl.training import Metrics, Trainer


class ActorCriticParams(NamedTuple):
    """Trainable parameters of the actor-critic agents (DDPG, TD3, SAC)."""

    actor: Any
    critic: Any  # stacked over the critics


# (params, obs [N, *obs_shape], key or None) -> action [N, A] in [-1, 1]: the agent's greedy
# action without a key, its exploring one with a key.
Select = Callable[[ActorCriticParams, jax.Array, jax.Array | None], jax.Array]


class ActorCriticNets(NamedTuple):
    """The networks and their optimizers (built once, bound into the agent's functions)."""

    actor: nn.Module  # DeterministicActor | GaussianActor: action_dim, obs_shape fields
    critic: CriticEnsemble
    actor_opt: optax.GradientTransformation
    critic_opt: optax.GradientTransformation


def make_nets(
    config: OffPolicyConfig,
    env: Environment,
    env_params: Any,
    name: str,
    actor_cls: type[nn.Module],
    num_critics: int,
) -> ActorCriticNets:
    """The nets of agent ``name`` on the base env (``ValueError`` unless its actions are a
    ``Box``), widths and activation from ``config``; both optimizers clip at
    ``config.max_grad_norm``."""
    space = check_action_space(env, env_params, name, Box)
    kw = dict(
        obs_shape=obs_shape(env, env_params),
        hidden=config.hidden_sizes,
        activation=config.activation,
    )
    return ActorCriticNets(
        actor=actor_cls(action_dim=int(space.shape[-1]), **kw),
        critic=CriticEnsemble(num_critics=num_critics, **kw),
        actor_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
        critic_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
    )


def init_params(nets: ActorCriticNets, key: jax.Array) -> ActorCriticParams:
    """Fresh actor and critic parameters (independent keys)."""
    key_actor, key_critic = jax.random.split(key)
    obs = jnp.zeros(nets.actor.obs_shape, jnp.float32)
    action = jnp.zeros((nets.actor.action_dim,), jnp.float32)
    return ActorCriticParams(
        actor=nets.actor.init(key_actor, obs),
        critic=nets.critic.init(key_critic, obs, action),
    )


def critic_loss(
    critic: CriticEnsemble, critic_params: Any, batch: Transition, target: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """``sum_i mean_b (Q_i(s_b, a_b) - target_b)^2`` and ``Q [C, B]``; ``target [B]``."""
    q = critic.apply(critic_params, batch.obs, batch.action)  # [C, B]
    return jnp.sum(jnp.mean((q - target[None]) ** 2, axis=-1)), q


def critic_update(
    nets: ActorCriticNets,
    critic_params: Any,
    critic_opt_state: Any,
    batch: Transition,
    target: jax.Array,
) -> tuple[Any, Any, jax.Array, jax.Array]:
    """One Adam step of :func:`critic_loss`: ``(critic_params, critic_opt_state, loss, q)``."""
    (loss, q), grads = jax.value_and_grad(critic_loss, argnums=1, has_aux=True)(
        nets.critic, critic_params, batch, target
    )
    critic_params, critic_opt_state = apply_gradients(
        nets.critic_opt, grads, critic_opt_state, critic_params
    )
    return critic_params, critic_opt_state, loss, q


def trainable_params(state: Any) -> ActorCriticParams:
    """``Trainer.params`` of a state with ``actor_params`` and ``critic_params`` fields."""
    return ActorCriticParams(actor=state.actor_params, critic=state.critic_params)


class AgentParts(NamedTuple):
    """An actor-critic agent's functions for one config (see :func:`make_continuous_train`)."""

    init: Callable[[jax.Array], Any]
    learn: Callable[[Any, Transition, jax.Array], tuple[Any, Metrics]]
    select: Select


def make_continuous_train(
    config: OffPolicyConfig,
    env: Environment,
    env_params: Any,
    parts: Callable[[OffPolicyConfig], AgentParts],
) -> Trainer:
    """The off-policy trainer of an actor-critic agent: ``parts(config)`` gives ``init`` and
    ``learn`` as :class:`~jaxrl.agents.off_policy.OffPolicyAgent` takes them and the
    ``select`` that :func:`explore` acts with; ``Trainer.params`` = :func:`trainable_params`.
    ``parts`` is called on the config the program receives (numeric fields as arguments)."""
    return make_off_policy_train(config, env, env_params, functools.partial(_agent, parts))


def _agent(parts: Callable[[OffPolicyConfig], AgentParts], config: OffPolicyConfig):
    p = parts(config)
    return OffPolicyAgent(
        init=p.init,
        explore=functools.partial(explore, p.select),
        learn=p.learn,
        params=trainable_params,
    )


def make_continuous_policy(
    config: OffPolicyConfig, env: Environment, env_params: Any, select: Select
) -> Act:
    """:func:`~jaxrl.agents.off_policy.make_off_policy_policy` with ``select``:
    ``act(carry_or_params, obs, key=None)`` on the base env; params: ``Trainer.params(carry)``
    (an :class:`ActorCriticParams`)."""
    return make_off_policy_policy(config, env, env_params, trainable_params, select)


def explore(
    select: Select, state: Any, obs: jax.Array, key: jax.Array, env_steps: jax.Array
) -> tuple[jax.Array, Metrics]:
    """:class:`~jaxrl.agents.off_policy.OffPolicyAgent`'s ``explore``: ``select`` with the
    state's :func:`trainable_params` and ``key`` (no schedule, no metrics)."""
    del env_steps
    return select(trainable_params(state), obs, key), {}


__all__ = [
    "ActorCriticNets",
    "AgentParts",
    "ActorCriticParams",
    "Select",
    "critic_loss",
    "critic_update",
    "explore",
    "init_params",
    "make_continuous_policy",
    "make_continuous_train",
    "make_nets",
    "trainable_params",
]
