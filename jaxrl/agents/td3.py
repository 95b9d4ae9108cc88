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
from collections.abc import Callable
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment
from jaxrl.agents.off_policy import ActorCriticParams, OffPolicyConfig, continuous
from jaxrl.agents.optim import apply_gradients
from jaxrl.algorithms import Act
from jaxrl.config import check_positive_int, check_range, document_fields
from jaxrl.nets.qnets import DeterministicActor
from jaxrl.replay import Transition
from jaxrl.targets import bootstrap_target, polyak_update
from jaxrl.training import Metrics, Trainer


@document_fields
@dataclasses.dataclass(frozen=True)
class DeterministicConfig(OffPolicyConfig):
    """The fields DDPG and TD3 share (each config subclasses it)."""

    learning_starts: int = 25_000
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise (in [-1, 1] units)
    policy_delay: int = 1  # critic updates per actor (and target) update

    def __post_init__(self):
        super().__post_init__()
        check_range("exploration_noise", self.exploration_noise, 0.0)
        check_positive_int("policy_delay", self.policy_delay)


@document_fields
@dataclasses.dataclass(frozen=True)
class TD3Config(DeterministicConfig):
    """TD3 settings."""

    policy_noise: float = 0.2  # std of the target-policy smoothing noise
    noise_clip: float = 0.5
    policy_delay: int = 2

    def __post_init__(self):
        super().__post_init__()
        check_range("policy_noise", self.policy_noise, 0.0)
        check_range("noise_clip", self.noise_clip, 0.0)


@flax.struct.dataclass
class TD3State:
    actor_params: Any
    critic_params: Any  # stacked over the critics
    target_actor_params: Any
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    step: jax.Array  # [] int32 gradient updates done


class DeterministicSettings(NamedTuple):
    """The algorithm's knobs (DDPG and TD3 differ only here); numeric ones may be traced."""

    gamma: Any
    tau: Any
    exploration_noise: Any
    policy_noise: Any
    noise_clip: Any
    policy_delay: int


def deterministic_settings(
    config: DeterministicConfig, policy_noise: Any = 0.0, noise_clip: Any = 0.0
) -> DeterministicSettings:
    """The settings of ``config``; target smoothing off unless given (DDPG has none)."""
    return DeterministicSettings(
        gamma=config.gamma,
        tau=config.tau,
        exploration_noise=config.exploration_noise,
        policy_noise=policy_noise,
        noise_clip=noise_clip,
        policy_delay=config.policy_delay,
    )


def _init(nets: continuous.ActorCriticNets, key: jax.Array) -> TD3State:
    params = continuous.init_params(nets, key)
    return TD3State(
        actor_params=params.actor,
        critic_params=params.critic,
        target_actor_params=params.actor,
        target_critic_params=params.critic,
        actor_opt_state=nets.actor_opt.init(params.actor),
        critic_opt_state=nets.critic_opt.init(params.critic),
        step=jnp.zeros((), jnp.int32),
    )


def _select(
    nets: continuous.ActorCriticNets,
    exploration_noise: Any,
    params: ActorCriticParams,
    obs: jax.Array,
    key: jax.Array | None,
) -> jax.Array:
    """``mu(obs)`` when ``key`` is None, else ``clip(mu(obs) + N(0, exploration_noise), -1,
    1)``; ``[N, A]``."""
    mu = nets.actor.apply(params.actor, obs)
    return mu if key is None else _with_noise(mu, exploration_noise, key)


def _with_noise(mu: jax.Array, std: Any, key: jax.Array) -> jax.Array:
    """``clip(mu + N(0, std^2), -1, 1)``, the shape of ``mu``."""
    return jnp.clip(mu + std * jax.random.normal(key, mu.shape, mu.dtype), -1.0, 1.0)


def _actor_loss(
    nets: continuous.ActorCriticNets, actor_params: Any, critic_params: Any, obs: jax.Array
) -> jax.Array:
    q = nets.critic.apply(critic_params, obs, nets.actor.apply(actor_params, obs))
    return -jnp.mean(q[0])


def _actor_and_targets(
    settings: DeterministicSettings,
    nets: continuous.ActorCriticNets,
    state: TD3State,
    obs: jax.Array,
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
    settings: DeterministicSettings,
    nets: continuous.ActorCriticNets,
    state: TD3State,
    batch: Transition,
    key: jax.Array,
) -> tuple[TD3State, Metrics]:
    next_mu = nets.actor.apply(state.target_actor_params, batch.next_obs)
    noise = settings.policy_noise * jax.random.normal(key, next_mu.shape, next_mu.dtype)
    noise = jnp.clip(noise, -settings.noise_clip, settings.noise_clip)
    next_action = jnp.clip(next_mu + noise, -1.0, 1.0)
    q_next = nets.critic.apply(state.target_critic_params, batch.next_obs, next_action)
    target = bootstrap_target(
        batch.reward, batch.terminated, jnp.min(q_next, axis=0), settings.gamma
    )
    target = jax.lax.stop_gradient(target)

    critic_params, critic_opt_state, critic_loss, q = continuous.critic_update(
        nets, state.critic_params, state.critic_opt_state, batch, target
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
    config: DeterministicConfig,
    env: Environment,
    env_params: Any,
    *,
    name: str,
    num_critics: int,
    settings: Callable[[DeterministicConfig], DeterministicSettings],
) -> Trainer:
    """The DDPG/TD3 family: ``num_critics`` critics, smoothing and delay from
    ``settings(config)`` (applied to the config the program receives)."""
    parts = functools.partial(
        _parts,
        env=env,
        env_params=env_params,
        name=name,
        num_critics=num_critics,
        settings=settings,
    )
    return continuous.make_continuous_train(config, env, env_params, parts)


def _parts(
    config: DeterministicConfig,
    env: Environment,
    env_params: Any,
    name: str,
    num_critics: int,
    settings: Callable[[DeterministicConfig], DeterministicSettings],
) -> continuous.AgentParts:
    nets = continuous.make_nets(config, env, env_params, name, DeterministicActor, num_critics)
    knobs = settings(config)
    return continuous.AgentParts(
        init=functools.partial(_init, nets),
        learn=functools.partial(_learn, knobs, nets),
        select=functools.partial(_select, nets, knobs.exploration_noise),
    )


def make_deterministic_policy(
    config: DeterministicConfig, env: Environment, env_params: Any, *, name: str
) -> Act:
    """``act(carry_or_params, obs, key=None)`` of a deterministic actor (exploration noise
    iff key)."""
    # The actor is the same for any num_critics.
    nets = continuous.make_nets(config, env, env_params, name, DeterministicActor, 1)
    select = functools.partial(_select, nets, config.exploration_noise)
    return continuous.make_continuous_policy(config, env, env_params, select)


def make_train(config: TD3Config, env: Environment, env_params: Any) -> Trainer:
    """TD3 trainer on the base env ``env`` (``Box`` actions); see :mod:`off_policy`."""
    return make_deterministic_train(
        config,
        env,
        env_params,
        name="TD3",
        num_critics=2,
        settings=_td3_settings,
    )


def _td3_settings(config: TD3Config) -> DeterministicSettings:
    return deterministic_settings(config, config.policy_noise, config.noise_clip)


def make_policy(config: TD3Config, env: Environment, env_params: Any) -> Act:
    """``act(carry_or_params, obs, key=None)``: ``mu(obs)`` when ``key`` is None, else with
    exploration noise; actions in the base env's bounds. Params: ``Trainer.params(carry)``
    (an ``ActorCriticParams``)."""
    return make_deterministic_policy(config, env, env_params, name="TD3")


__all__ = [
    "DeterministicConfig",
    "DeterministicSettings",
    "TD3Config",
    "TD3State",
    "deterministic_settings",
    "make_deterministic_policy",
    "make_deterministic_train",
    "make_policy",
    "make_train",
]
