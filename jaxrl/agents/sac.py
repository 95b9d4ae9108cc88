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
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import optax

from envs.core import Environment
from envs.spaces import Box
from jaxrl.agents.off_policy import (
    ActorCriticParams,
    OffPolicyAgent,
    OffPolicyConfig,
    bootstrap_target,
    check_action_space,
    make_act,
    make_off_policy_train,
    obs_shape,
)
from jaxrl.agents.optim import apply_gradients, make_optimizer
from jaxrl.config import check_positive_int, check_range
from jaxrl.nets.distributions import TanhGaussian
from jaxrl.nets.qnets import CriticEnsemble, GaussianActor
from jaxrl.replay import Transition
from jaxrl.targets import periodic_update
from jaxrl.training import Trainer


@dataclasses.dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    """SAC settings. Numeric (vmappable): ``learning_rate``, ``gamma``, ``tau``,
    ``init_alpha``, ``target_entropy_scale``, ``reward_scaling``, ``max_grad_norm``."""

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


class _Nets(NamedTuple):
    actor: GaussianActor
    critic: CriticEnsemble
    actor_opt: optax.GradientTransformation
    critic_opt: optax.GradientTransformation
    alpha_opt: optax.GradientTransformation


def _nets(config: SACConfig, env: Environment, env_params: Any) -> _Nets:
    """The networks and optimizers of ``make_train`` and ``make_policy`` (built in one place)."""
    space = check_action_space(env, env_params, "SAC", Box)
    kw = dict(
        obs_shape=obs_shape(env, env_params),
        hidden=config.hidden_sizes,
        activation=config.activation,
    )
    return _Nets(
        actor=GaussianActor(action_dim=int(space.shape[-1]), **kw),
        critic=CriticEnsemble(num_critics=config.num_critics, **kw),
        actor_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
        critic_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
        alpha_opt=make_optimizer(config.learning_rate),
    )


def _policy(nets: _Nets, actor_params: Any, obs: jax.Array) -> TanhGaussian:
    return TanhGaussian(*nets.actor.apply(actor_params, obs))


def _params(state: SACState) -> ActorCriticParams:
    return ActorCriticParams(actor=state.actor_params, critic=state.critic_params)


def _init(config: SACConfig, nets: _Nets, key: jax.Array) -> SACState:
    key_actor, key_critic = jax.random.split(key)
    obs = jnp.zeros(nets.actor.obs_shape, jnp.float32)
    action = jnp.zeros((nets.actor.action_dim,), jnp.float32)
    actor_params = nets.actor.init(key_actor, obs)
    critic_params = nets.critic.init(key_critic, obs, action)
    log_alpha = jnp.log(jnp.asarray(config.init_alpha, jnp.float32))
    return SACState(
        actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=critic_params,
        log_alpha=log_alpha,
        actor_opt_state=nets.actor_opt.init(actor_params),
        critic_opt_state=nets.critic_opt.init(critic_params),
        alpha_opt_state=nets.alpha_opt.init(log_alpha),
        step=jnp.zeros((), jnp.int32),
    )


def _explore(
    nets: _Nets, state: SACState, obs: jax.Array, key: jax.Array, env_steps: jax.Array
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Samples ``a ~ pi(.|obs)``, ``[N, A]`` in ``(-1, 1)``."""
    del env_steps
    return _policy(nets, state.actor_params, obs).sample(key), {}


def _critic_loss(
    nets: _Nets, critic_params: Any, batch: Transition, target: jax.Array
) -> tuple[jax.Array, jax.Array]:
    q = nets.critic.apply(critic_params, batch.obs, batch.action)  # [C, B]
    return jnp.sum(jnp.mean((q - target[None]) ** 2, axis=-1)), q


def _actor_loss(
    nets: _Nets,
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
    config: SACConfig, nets: _Nets, state: SACState, batch: Transition, key: jax.Array
) -> tuple[SACState, dict[str, jax.Array]]:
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
    (critic_loss, q), grads = jax.value_and_grad(_critic_loss, argnums=1, has_aux=True)(
        nets, state.critic_params, batch, target
    )
    critic_params, critic_opt_state = apply_gradients(
        nets.critic_opt, grads, state.critic_opt_state, state.critic_params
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
        nets.alpha_opt, grads, state.alpha_opt_state, state.log_alpha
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
    nets = _nets(config, env, env_params)
    agent = OffPolicyAgent(
        init=functools.partial(_init, config, nets),
        explore=functools.partial(_explore, nets),
        learn=functools.partial(_learn, config, nets),
        params=_params,
    )
    return make_off_policy_train(config, env, env_params, agent)


def make_policy(config: SACConfig, env: Environment, env_params: Any):
    """``act(params_or_carry, obs, key=None)``: ``tanh(mean)`` when ``key`` is None, else a
    sample; actions in the base env's bounds. Params: ``Trainer.params(carry)``
    (an ``ActorCriticParams``)."""
    nets = _nets(config, env, env_params)

    def select(params: ActorCriticParams, obs: jax.Array, key: jax.Array | None) -> jax.Array:
        pi = _policy(nets, params.actor, obs)
        return pi.mode() if key is None else pi.sample(key)

    return make_act(config, env, env_params, _params, select)


__all__ = ["SACConfig", "SACState", "make_policy", "make_train"]
