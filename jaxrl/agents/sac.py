"""SAC (Haarnoja et al., 2018) with twin critics and automatic entropy tuning.

A tanh-Gaussian actor (:class:`jaxrl.nets.distributions.TanhGaussian`: actions in ``(-1, 1)``, the
env is wrapped in ``RescaleAction``), ``num_critics`` critics with Polyak-averaged targets and
a learned temperature ``alpha`` driven to the target entropy ``-target_entropy_scale * |A|``.
Per gradient update, on one minibatch (CleanRL's ``sac_continuous_action.py``):

* critics regress onto ``r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s'))``
  with ``a' ~ pi(.|s')``;
* the actor minimises ``alpha log pi(a|s) - min_i Q_i(s, a)``, ``a ~ pi(.|s)``
  (reparameterised);
* ``log alpha`` minimises ``-alpha (log pi(a|s) + target_entropy)`` (``autotune``);
* targets move by Polyak averaging with ``tau`` every ``target_update_period`` updates.

Brax-style scaling for MJX locomotion: ``num_envs`` parallel envs, ``grad_updates_per_step``
SGD steps per env step, ``reward_scaling``, ``normalize_observations``. The trained actor
parameters are ``carry.learner.actor_params`` (a :class:`SACState`); ``Trainer.params`` gives
actor and critics.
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
from jaxrl.agents.off_policy import ActorCriticParams, OffPolicyConfig, continuous
from jaxrl.agents.optim import apply_gradients, make_optimizer
from jaxrl.algorithms import Act
from jaxrl.config import check_positive_int, check_range, document_fields
from jaxrl.nets.distributions import TanhGaussian
from jaxrl.nets.qnets import GaussianActor
from jaxrl.replay import Transition
from jaxrl.targets import bootstrap_target, periodic_update
from jaxrl.training import Metrics, Trainer


@document_fields
@dataclasses.dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    """SAC settings."""

    autotune: bool = True  # learn alpha; else alpha stays init_alpha
    init_alpha: float = 1.0
    target_entropy_scale: float = 1.0  # target entropy = -scale * |A|
    num_critics: int = 2
    target_update_period: int = 1  # gradient updates between target updates

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.autotune, bool):
            raise ValueError(f"autotune must be a bool, got {self.autotune!r}")
        check_range("init_alpha", self.init_alpha, 0.0, low_open=True)
        check_range("target_entropy_scale", self.target_entropy_scale)
        check_positive_int("num_critics", self.num_critics)
        check_positive_int("target_update_period", self.target_update_period)


@flax.struct.dataclass
class SACState:
    actor_params: Any
    critic_params: Any  # stacked over the critics
    target_critic_params: Any
    log_alpha: jax.Array  # [] log temperature
    actor_opt_state: Any
    critic_opt_state: Any
    alpha_opt_state: Any
    step: jax.Array  # [] int32 gradient updates done


def _nets(config: SACConfig, env: Environment, env_params: Any) -> continuous.ActorCriticNets:
    """The networks and optimizers of ``make_train`` and ``make_policy`` (built in one place)."""
    return continuous.make_nets(config, env, env_params, "SAC", GaussianActor, config.num_critics)


def _policy(nets: continuous.ActorCriticNets, actor_params: Any, obs: jax.Array) -> TanhGaussian:
    return TanhGaussian(*nets.actor.apply(actor_params, obs))


def _init(
    config: SACConfig,
    nets: continuous.ActorCriticNets,
    alpha_opt: optax.GradientTransformation,
    key: jax.Array,
) -> SACState:
    params = continuous.init_params(nets, key)
    log_alpha = jnp.log(jnp.asarray(config.init_alpha, jnp.float32))
    return SACState(
        actor_params=params.actor,
        critic_params=params.critic,
        target_critic_params=params.critic,
        log_alpha=log_alpha,
        actor_opt_state=nets.actor_opt.init(params.actor),
        critic_opt_state=nets.critic_opt.init(params.critic),
        alpha_opt_state=alpha_opt.init(log_alpha),
        step=jnp.zeros((), jnp.int32),
    )


def _select(
    nets: continuous.ActorCriticNets,
    params: ActorCriticParams,
    obs: jax.Array,
    key: jax.Array | None,
) -> jax.Array:
    """``tanh(mean)`` when ``key`` is None, else a sample ``a ~ pi(.|obs)``; ``[N, A]`` in
    ``(-1, 1)``."""
    pi = _policy(nets, params.actor, obs)
    return pi.mode() if key is None else pi.sample(key)


def _actor_loss(
    nets: continuous.ActorCriticNets,
    actor_params: Any,
    critic_params: Any,
    alpha: jax.Array,
    obs: jax.Array,
    key: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    action, log_prob = _policy(nets, actor_params, obs).sample_and_log_prob(key)
    q = jnp.min(nets.critic.apply(critic_params, obs, action), axis=0)
    return jnp.mean(alpha * log_prob - q), log_prob


def _alpha_loss(log_alpha: jax.Array, log_prob: jax.Array, target_entropy: jax.Array) -> jax.Array:
    return -jnp.mean(jnp.exp(log_alpha) * (log_prob + target_entropy))


def _learn(
    config: SACConfig,
    nets: continuous.ActorCriticNets,
    alpha_opt: optax.GradientTransformation,
    state: SACState,
    batch: Transition,
    key: jax.Array,
) -> tuple[SACState, Metrics]:
    key_next, key_actor = jax.random.split(key)
    alpha = jnp.exp(state.log_alpha)

    # Critics.
    next_action, next_log_prob = _policy(
        nets, state.actor_params, batch.next_obs
    ).sample_and_log_prob(key_next)
    q_next = nets.critic.apply(state.target_critic_params, batch.next_obs, next_action)
    v_next = jnp.min(q_next, axis=0) - alpha * next_log_prob
    target = jax.lax.stop_gradient(
        bootstrap_target(batch.reward, batch.terminated, v_next, config.gamma)
    )
    critic_params, critic_opt_state, critic_loss, q = continuous.critic_update(
        nets, state.critic_params, state.critic_opt_state, batch, target
    )

    # Actor, against the updated critics.
    (actor_loss, log_prob), grads = jax.value_and_grad(_actor_loss, argnums=1, has_aux=True)(
        nets, state.actor_params, critic_params, alpha, batch.obs, key_actor
    )
    actor_params, actor_opt_state = apply_gradients(
        nets.actor_opt, grads, state.actor_opt_state, state.actor_params
    )

    # Temperature.
    target_entropy = -config.target_entropy_scale * nets.actor.action_dim
    log_prob = jax.lax.stop_gradient(log_prob)
    alpha_loss, grads = jax.value_and_grad(_alpha_loss)(state.log_alpha, log_prob, target_entropy)
    log_alpha, alpha_opt_state = apply_gradients(
        alpha_opt, grads, state.alpha_opt_state, state.log_alpha
    )
    if not config.autotune:
        log_alpha, alpha_opt_state = state.log_alpha, state.alpha_opt_state

    step = state.step + 1
    new_state = SACState(
        actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=periodic_update(
            state.target_critic_params, critic_params, step, config.target_update_period, config.tau
        ),
        log_alpha=log_alpha,
        actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state,
        alpha_opt_state=alpha_opt_state,
        step=step,
    )
    metrics = {
        "critic_loss": critic_loss,
        "actor_loss": actor_loss,
        "alpha_loss": alpha_loss,
        "alpha": alpha,
        "entropy": -jnp.mean(log_prob),
        "q_mean": jnp.mean(q),
    }
    return new_state, metrics


def make_train(config: SACConfig, env: Environment, env_params: Any) -> Trainer:
    """SAC trainer on the base env ``env`` (``Box`` actions); see :mod:`off_policy`."""
    parts = functools.partial(_parts, env=env, env_params=env_params)
    return continuous.make_continuous_train(config, env, env_params, parts)


def _parts(config: SACConfig, env: Environment, env_params: Any) -> continuous.AgentParts:
    nets = _nets(config, env, env_params)
    alpha_opt = make_optimizer(config.learning_rate)
    return continuous.AgentParts(
        init=functools.partial(_init, config, nets, alpha_opt),
        learn=functools.partial(_learn, config, nets, alpha_opt),
        select=functools.partial(_select, nets),
    )


def make_policy(config: SACConfig, env: Environment, env_params: Any) -> Act:
    """``act(carry_or_params, obs, key=None)``: ``tanh(mean)`` when ``key`` is None, else a
    sample; actions in the base env's bounds. Params: ``Trainer.params(carry)``
    (an ``ActorCriticParams``)."""
    select = functools.partial(_select, _nets(config, env, env_params))
    return continuous.make_continuous_policy(config, env, env_params, select)


__all__ = ["SACConfig", "SACState", "make_policy", "make_train"]
