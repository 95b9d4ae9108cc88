"""TD3 (Fujimoto et al., 2018): twin critics, target policy smoothing, delayed actor updates.

Also the deterministic actor-critic core that :mod:`jaxrl.agents.ddpg` reuses (DDPG is this
learner with one critic, no target smoothing and no delay). The actor outputs actions in
``[-1, 1]`` (the env is wrapped in ``RescaleAction``); exploration adds Gaussian noise of
std ``exploration_noise``. Per gradient update (CleanRL's ``td3_continuous_action.py``):

* critics regress onto ``r + gamma (1 - terminated) min_i Q'_i(s', clip(mu'(s') + eps))``
  with ``eps = clip(N(0, policy_noise), -noise_clip, noise_clip)``;
* every ``policy_delay``-th update: the actor ascends ``Q_1(s, mu(s))`` and all targets move
  by Polyak averaging with ``tau``.

The trained actor parameters are ``carry.learner.actor_params`` (a :class:`TD3State`).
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
from jaxrl.nets.qnets import CriticEnsemble, DeterministicActor
from jaxrl.replay import Transition
from jaxrl.targets import polyak_update
from jaxrl.training import Trainer


@dataclasses.dataclass(frozen=True)
class TD3Config(OffPolicyConfig):
    """TD3 settings. Numeric (vmappable): ``learning_rate``, ``gamma``, ``tau``,
    ``exploration_noise``, ``policy_noise``, ``noise_clip``, ``reward_scaling``."""

    learning_starts: int = 25_000
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise (in [-1, 1] units)
    policy_noise: float = 0.2  # std of the target-policy smoothing noise
    noise_clip: float = 0.5
    policy_delay: int = 2  # critic updates per actor (and target) update

    def __post_init__(self):
        super().__post_init__()
        check_range("exploration_noise", self.exploration_noise, 0.0)
        check_range("policy_noise", self.policy_noise, 0.0)
        check_range("noise_clip", self.noise_clip, 0.0)
        check_positive_int("policy_delay", self.policy_delay)


@flax.struct.dataclass
class TD3State:
    actor_params: Any
    critic_params: Any  # stacked over the critics
    target_actor_params: Any
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    step: jax.Array  # [] int32 gradient updates done


class _Nets(NamedTuple):
    actor: DeterministicActor
    critic: CriticEnsemble
    actor_opt: optax.GradientTransformation
    critic_opt: optax.GradientTransformation


class DeterministicSettings(NamedTuple):
    """The algorithm's knobs (DDPG and TD3 differ only here); numeric ones may be traced."""

    gamma: Any
    tau: Any
    exploration_noise: Any
    policy_noise: Any
    noise_clip: Any
    policy_delay: int


def _nets(config: OffPolicyConfig, env: Environment, env_params: Any, name: str, num_critics: int):
    """The networks and optimizers of ``make_train`` and ``make_policy`` (built in one place)."""
    space = check_action_space(env, env_params, name, Box)
    kw = dict(
        obs_shape=obs_shape(env, env_params),
        hidden=config.hidden_sizes,
        activation=config.activation,
    )
    return _Nets(
        actor=DeterministicActor(action_dim=int(space.shape[-1]), **kw),
        critic=CriticEnsemble(num_critics=num_critics, **kw),
        actor_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
        critic_opt=make_optimizer(config.learning_rate, config.max_grad_norm),
    )


def _params(state: TD3State) -> ActorCriticParams:
    return ActorCriticParams(actor=state.actor_params, critic=state.critic_params)


def _init(nets: _Nets, key: jax.Array) -> TD3State:
    key_actor, key_critic = jax.random.split(key)
    obs = jnp.zeros(nets.actor.obs_shape, jnp.float32)
    action = jnp.zeros((nets.actor.action_dim,), jnp.float32)
    actor_params = nets.actor.init(key_actor, obs)
    critic_params = nets.critic.init(key_critic, obs, action)
    return TD3State(
        actor_params=actor_params,
        critic_params=critic_params,
        target_actor_params=actor_params,
        target_critic_params=critic_params,
        actor_opt_state=nets.actor_opt.init(actor_params),
        critic_opt_state=nets.critic_opt.init(critic_params),
        step=jnp.zeros((), jnp.int32),
    )


def _explore(
    settings: DeterministicSettings,
    nets: _Nets,
    state: TD3State,
    obs: jax.Array,
    key: jax.Array,
    env_steps: jax.Array,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """``clip(mu(obs) + N(0, exploration_noise), -1, 1)``, ``[N, A]``."""
    del env_steps
    mu = nets.actor.apply(state.actor_params, obs)
    noise = settings.exploration_noise * jax.random.normal(key, mu.shape, mu.dtype)
    return jnp.clip(mu + noise, -1.0, 1.0), {}


def _critic_loss(
    nets: _Nets, critic_params: Any, batch: Transition, target: jax.Array
) -> tuple[jax.Array, jax.Array]:
    q = nets.critic.apply(critic_params, batch.obs, batch.action)  # [C, B]
    return jnp.sum(jnp.mean((q - target[None]) ** 2, axis=-1)), q


def _actor_loss(nets: _Nets, actor_params: Any, critic_params: Any, obs: jax.Array) -> jax.Array:
    q = nets.critic.apply(critic_params, obs, nets.actor.apply(actor_params, obs))
    return -jnp.mean(q[0])


def _actor_and_targets(
    settings: DeterministicSettings, nets: _Nets, state: TD3State, obs: jax.Array
) -> tuple[TD3State, jax.Array]:
    loss, grads = jax.value_and_grad(_actor_loss, argnums=1)(
        nets, state.actor_params, state.critic_params, obs
    )
    actor_params, actor_opt_state = apply_gradients(
        nets.actor_opt, grads, state.actor_opt_state, state.actor_params
    )
    state = state.replace(
        actor_params=actor_params,
        actor_opt_state=actor_opt_state,
        target_actor_params=polyak_update(state.target_actor_params, actor_params, settings.tau),
        target_critic_params=polyak_update(
            state.target_critic_params, state.critic_params, settings.tau
        ),
    )
    return state, loss


def _learn(
    settings: DeterministicSettings, nets: _Nets, state: TD3State, batch: Transition, key: jax.Array
) -> tuple[TD3State, dict[str, jax.Array]]:
    next_mu = nets.actor.apply(state.target_actor_params, batch.next_obs)
    noise = settings.policy_noise * jax.random.normal(key, next_mu.shape, next_mu.dtype)
    noise = jnp.clip(noise, -settings.noise_clip, settings.noise_clip)
    next_action = jnp.clip(next_mu + noise, -1.0, 1.0)
    q_next = nets.critic.apply(state.target_critic_params, batch.next_obs, next_action)
    target = bootstrap_target(
        batch.reward, batch.terminated, jnp.min(q_next, axis=0), settings.gamma
    )
    target = jax.lax.stop_gradient(target)

    (critic_loss, q), grads = jax.value_and_grad(_critic_loss, argnums=1, has_aux=True)(
        nets, state.critic_params, batch, target
    )
    critic_params, critic_opt_state = apply_gradients(
        nets.critic_opt, grads, state.critic_opt_state, state.critic_params
    )
    state = state.replace(
        critic_params=critic_params,
        critic_opt_state=critic_opt_state,
        step=state.step + 1,
    )

    def skip(s: TD3State, _: jax.Array) -> tuple[TD3State, jax.Array]:
        return s, jnp.full((), jnp.nan, jnp.float32)

    update_actor = state.step % settings.policy_delay == 0
    state, actor_loss = jax.lax.cond(
        update_actor, functools.partial(_actor_and_targets, settings, nets), skip, state, batch.obs
    )
    metrics = {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": jnp.mean(q)}
    return state, metrics


def make_deterministic_train(
    config: OffPolicyConfig,
    env: Environment,
    env_params: Any,
    *,
    name: str,
    num_critics: int,
    settings: DeterministicSettings,
) -> Trainer:
    """The DDPG/TD3 family: ``num_critics`` critics, smoothing and delay from ``settings``."""
    nets = _nets(config, env, env_params, name, num_critics)
    agent = OffPolicyAgent(
        init=functools.partial(_init, nets),
        explore=functools.partial(_explore, settings, nets),
        learn=functools.partial(_learn, settings, nets),
        params=_params,
    )
    return make_off_policy_train(config, env, env_params, agent)


def make_deterministic_policy(
    config: OffPolicyConfig, env: Environment, env_params: Any, *, name: str, exploration_noise: Any
):
    """``act(params_or_carry, obs, key=None)`` of a deterministic actor (noise iff key)."""
    nets = _nets(config, env, env_params, name, 1)  # the actor is the same for any num_critics

    def select(params: ActorCriticParams, obs: jax.Array, key: jax.Array | None) -> jax.Array:
        mu = nets.actor.apply(params.actor, obs)
        if key is None:
            return mu
        return jnp.clip(mu + exploration_noise * jax.random.normal(key, mu.shape), -1.0, 1.0)

    return make_act(config, env, env_params, _params, select)


def _settings(config: TD3Config) -> DeterministicSettings:
    return DeterministicSettings(
        gamma=config.gamma,
        tau=config.tau,
        exploration_noise=config.exploration_noise,
        policy_noise=config.policy_noise,
        noise_clip=config.noise_clip,
        policy_delay=config.policy_delay,
    )


def make_train(config: TD3Config, env: Environment, env_params: Any) -> Trainer:
    """TD3 trainer on the base env ``env`` (``Box`` actions); see :mod:`off_policy`."""
    return make_deterministic_train(
        config, env, env_params, name="TD3", num_critics=2, settings=_settings(config)
    )


def make_policy(config: TD3Config, env: Environment, env_params: Any):
    """``act(params_or_carry, obs, key=None)``: ``mu(obs)`` when ``key`` is None, else with
    exploration noise; actions in the base env's bounds. Params: ``Trainer.params(carry)``
    (an ``ActorCriticParams``)."""
    return make_deterministic_policy(
        config, env, env_params, name="TD3", exploration_noise=config.exploration_noise
    )


__all__ = [
    "DeterministicSettings",
    "TD3Config",
    "TD3State",
    "make_deterministic_policy",
    "make_deterministic_train",
    "make_policy",
    "make_train",
]
