"""Policy and value heads of the on-policy learners (flax.linen).

Heads wrap a torso from :mod:`jaxrl.nets.layers` (passed as a submodule):
:class:`CategoricalPolicy` and :class:`GaussianPolicy` return a distribution from
:mod:`jaxrl.nets.distributions`, :class:`ValueNet` returns ``V(s)``; :class:`ActorCritic`
pairs a policy and a value network in one parameter tree, and :func:`actor_critic_for` builds
one from the observation shape and the action space. ``activation`` names one of
:data:`jaxrl.nets.layers.ACTIVATIONS`.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.spaces import Box, Discrete, Space
from jaxrl.nets.distributions import Categorical, DiagGaussian
from jaxrl.nets.layers import orthogonal, torso_for


class CategoricalPolicy(nn.Module):
    """``obs [..., *obs_shape] -> Categorical(logits [..., num_actions])``."""

    torso: nn.Module
    num_actions: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> Categorical:
        logits = nn.Dense(self.num_actions, kernel_init=orthogonal(0.01))(self.torso(obs))
        return Categorical(logits)


class GaussianPolicy(nn.Module):
    """``obs -> DiagGaussian(mean [..., action_dim], log_std)``, state-independent log-std.

    ``log_std`` is one learned parameter vector ``[action_dim]`` (PPO's continuous policy,
    Schulman et al. 2017), initialised to ``init_log_std`` and broadcast over the batch.
    """

    torso: nn.Module
    action_dim: int
    init_log_std: float = 0.0

    @nn.compact
    def __call__(self, obs: jax.Array) -> DiagGaussian:
        mean = nn.Dense(self.action_dim, kernel_init=orthogonal(0.01))(self.torso(obs))
        log_std = self.param(
            "log_std", nn.initializers.constant(self.init_log_std), (self.action_dim,)
        )
        return DiagGaussian(mean, jnp.broadcast_to(log_std, mean.shape))


class ValueNet(nn.Module):
    """``obs [..., *obs_shape] -> V(obs) [...]``."""

    torso: nn.Module

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return nn.Dense(1, kernel_init=orthogonal(1.0))(self.torso(obs))[..., 0]


class ActorCritic(nn.Module):
    """A policy and a value network (separate torsos) in one parameter tree."""

    policy: nn.Module
    value: nn.Module

    def __call__(self, obs: jax.Array) -> tuple[Categorical | DiagGaussian, jax.Array]:
        return self.policy(obs), self.value(obs)


def policy_for(
    action_space: Space,
    obs_shape: tuple[int, ...],
    hidden: Sequence[int] = (64, 64),
    activation: str = "tanh",
    init_log_std: float = 0.0,
) -> nn.Module:
    """:class:`CategoricalPolicy` for ``Discrete``, :class:`GaussianPolicy` for 1-D ``Box``."""
    torso = torso_for(obs_shape, hidden, activation)
    if isinstance(action_space, Discrete):
        return CategoricalPolicy(torso, int(action_space.n))
    if isinstance(action_space, Box) and len(action_space.shape) == 1:
        return GaussianPolicy(torso, int(action_space.shape[0]), init_log_std)
    raise ValueError(
        f"No policy head for action space {action_space!r}: expected Discrete or a 1-D Box"
    )


def actor_critic_for(
    action_space: Space,
    obs_shape: tuple[int, ...],
    hidden: Sequence[int] = (64, 64),
    activation: str = "tanh",
    init_log_std: float = 0.0,
) -> ActorCritic:
    """Policy from :func:`policy_for` plus a :class:`ValueNet`, each with its own torso."""
    policy = policy_for(action_space, obs_shape, hidden, activation, init_log_std)
    return ActorCritic(policy, ValueNet(torso_for(obs_shape, hidden, activation)))


__all__ = [
    "ActorCritic",
    "CategoricalPolicy",
    "GaussianPolicy",
    "ValueNet",
    "actor_critic_for",
    "policy_for",
]
