"""Policy and value heads of the on-policy learners (flax.linen).

Heads wrap a torso from :mod:`jaxrl.nets.layers` (passed as a submodule):
:class:`CategoricalPolicy`, :class:`GaussianPolicy` and :class:`TanhNormalPolicy` return a
distribution from :mod:`jaxrl.nets.distributions` (each head's ``distribution`` names its
class), :class:`ValueNet` returns ``V(s)``; :class:`ActorCritic`
pairs a policy and a value network in one parameter tree, and :func:`actor_critic_for` builds
one from the observation shape and the action space. ``activation`` names one of
:data:`jaxrl.nets.layers.ACTIVATIONS`; the continuous policy's ``distribution`` one of
:data:`POLICY_DISTRIBUTIONS`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs.spaces import Box, Discrete, Space
from jaxrl.config import check_choice
from jaxrl.nets.distributions import Categorical, DiagGaussian, SoftplusTanhNormal
from jaxrl.nets.layers import orthogonal, torso_for


class CategoricalPolicy(nn.Module):
    """``obs [..., *obs_shape] -> Categorical(logits [..., num_actions])``."""

    torso: nn.Module
    num_actions: int
    distribution: ClassVar[type] = Categorical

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
    distribution: ClassVar[type] = DiagGaussian

    @nn.compact
    def __call__(self, obs: jax.Array) -> DiagGaussian:
        mean = nn.Dense(self.action_dim, kernel_init=orthogonal(0.01))(self.torso(obs))
        log_std = self.param(
            "log_std", nn.initializers.constant(self.init_log_std), (self.action_dim,)
        )
        return DiagGaussian(mean, jnp.broadcast_to(log_std, mean.shape))


class TanhNormalPolicy(nn.Module):
    """``obs -> SoftplusTanhNormal(loc, raw_scale)``, both ``[..., action_dim]``: brax PPO's
    policy, one Dense of ``2 * action_dim`` split into ``loc`` and the raw (pre-softplus)
    scale, so the scale depends on the state (initially ``softplus(0) + 0.001 ~ 0.694``)."""

    torso: nn.Module
    action_dim: int
    distribution: ClassVar[type] = SoftplusTanhNormal

    @nn.compact
    def __call__(self, obs: jax.Array) -> SoftplusTanhNormal:
        out = nn.Dense(2 * self.action_dim, kernel_init=orthogonal(0.01))(self.torso(obs))
        loc, raw_scale = jnp.split(out, 2, axis=-1)
        return SoftplusTanhNormal(loc, raw_scale)


# ``distribution`` of policy_for / actor_critic_for for a Box action space.
POLICY_DISTRIBUTIONS = ("gaussian", "tanh_normal")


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

    def __call__(
        self, obs: jax.Array
    ) -> tuple[Categorical | DiagGaussian | SoftplusTanhNormal, jax.Array]:
        return self.policy(obs), self.value(obs)


def policy_for(
    action_space: Space,
    obs_shape: tuple[int, ...],
    hidden: Sequence[int] = (64, 64),
    activation: str = "tanh",
    init_log_std: float = 0.0,
    distribution: str = "gaussian",
) -> nn.Module:
    """:class:`CategoricalPolicy` for ``Discrete``; for a 1-D ``Box`` :class:`GaussianPolicy`
    (``distribution="gaussian"``, initial log-std ``init_log_std``) or
    :class:`TanhNormalPolicy` (``"tanh_normal"``, actions in ``(-1, 1)``)."""
    check_choice("distribution", distribution, POLICY_DISTRIBUTIONS)
    torso = torso_for(obs_shape, hidden, activation)
    if isinstance(action_space, Discrete):
        if distribution != "gaussian":
            raise ValueError(
                f"distribution={distribution!r} is for continuous (Box) action spaces, "
                f"got {action_space!r}"
            )
        return CategoricalPolicy(torso, int(action_space.n))
    if isinstance(action_space, Box) and len(action_space.shape) == 1:
        action_dim = int(action_space.shape[0])
        if distribution == "tanh_normal":
            return TanhNormalPolicy(torso, action_dim)
        return GaussianPolicy(torso, action_dim, init_log_std)
    raise ValueError(
        f"No policy head for action space {action_space!r}: expected Discrete or a 1-D Box"
    )


def actor_critic_for(
    action_space: Space,
    obs_shape: tuple[int, ...],
    hidden: Sequence[int] = (64, 64),
    activation: str = "tanh",
    init_log_std: float = 0.0,
    distribution: str = "gaussian",
) -> ActorCritic:
    """Policy from :func:`policy_for` plus a :class:`ValueNet`, each with its own torso."""
    policy = policy_for(action_space, obs_shape, hidden, activation, init_log_std, distribution)
    return ActorCritic(policy, ValueNet(torso_for(obs_shape, hidden, activation)))


__all__ = [
    "POLICY_DISTRIBUTIONS",
    "ActorCritic",
    "CategoricalPolicy",
    "GaussianPolicy",
    "TanhNormalPolicy",
    "ValueNet",
    "actor_critic_for",
    "policy_for",
]
