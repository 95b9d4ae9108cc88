"""Q-function and actor heads for the off-policy agents (flax.linen).

* :class:`DiscreteQNetwork`: ``obs -> Q[A]`` over a torso from :func:`jaxrl.nets.layers.torso_for`
  (MLP for vectors, CNN for images): DQN.
* :class:`ContinuousCritic`: ``(obs, action) -> Q``; :class:`CriticEnsemble` stacks
  ``num_critics`` independent copies (twin critics of TD3/SAC) -> ``[num_critics, ...]``.
* :class:`DeterministicActor`: ``obs -> tanh(...)`` in ``[-1, 1]^A``: DDPG/TD3.
* :class:`GaussianActor`: ``obs -> (mean, log_std)`` of the pre-tanh Gaussian of SAC.

All modules accept any number of leading batch axes; ``activation`` names one of
:data:`jaxrl.nets.layers.ACTIVATIONS`.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxrl.nets.layers import MLP, torso_for


def _small_init() -> nn.initializers.Initializer:
    return nn.initializers.variance_scaling(1e-2, "fan_in", "uniform")


class DiscreteQNetwork(nn.Module):
    """``obs [..., *obs_shape] -> Q [..., num_actions]``."""

    num_actions: int
    obs_shape: tuple[int, ...]
    hidden: Sequence[int] = (120, 84)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        torso = torso_for(self.obs_shape, self.hidden, self.activation)
        return nn.Dense(self.num_actions)(torso(obs))


class ContinuousCritic(nn.Module):
    """``(obs [..., *obs_shape], action [..., A]) -> Q [...]``.

    Vector observations are concatenated with the action before the MLP (Fujimoto et al.,
    2018); image observations first go through a CNN torso.
    """

    obs_shape: tuple[int, ...]
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        if len(self.obs_shape) > 1:
            obs = torso_for(self.obs_shape)(obs)
        else:
            obs = obs.reshape(obs.shape[: obs.ndim - len(self.obs_shape)] + (-1,))
        x = jnp.concatenate([obs.astype(jnp.float32), action.astype(jnp.float32)], axis=-1)
        x = MLP(tuple(self.hidden), self.activation)(x)
        return nn.Dense(1)(x)[..., 0]


class CriticEnsemble(nn.Module):
    """``num_critics`` independent :class:`ContinuousCritic` s -> ``Q [num_critics, ...]``."""

    obs_shape: tuple[int, ...]
    num_critics: int = 2
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        ensemble = nn.vmap(
            ContinuousCritic,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.num_critics,
        )
        return ensemble(self.obs_shape, self.hidden, self.activation)(obs, action)


class DeterministicActor(nn.Module):
    """``obs -> mu(obs)`` in ``[-1, 1]^action_dim`` (tanh output)."""

    action_dim: int
    obs_shape: tuple[int, ...]
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        torso = torso_for(self.obs_shape, self.hidden, self.activation)
        return jnp.tanh(nn.Dense(self.action_dim, kernel_init=_small_init())(torso(obs)))


class GaussianActor(nn.Module):
    """``obs -> (mean, log_std)``, each ``[..., action_dim]``, of SAC's pre-tanh Gaussian.

    ``log_std`` is squashed smoothly into ``[log_std_min, log_std_max]`` (as in CleanRL's SAC).
    """

    action_dim: int
    obs_shape: tuple[int, ...]
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    log_std_min: float = -5.0
    log_std_max: float = 2.0

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        torso = torso_for(self.obs_shape, self.hidden, self.activation)
        features = torso(obs)
        mean = nn.Dense(self.action_dim, kernel_init=_small_init())(features)
        raw = jnp.tanh(nn.Dense(self.action_dim, kernel_init=_small_init())(features))
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (raw + 1.0)
        return mean, log_std


__all__ = [
    "ContinuousCritic",
    "CriticEnsemble",
    "DeterministicActor",
    "DiscreteQNetwork",
    "GaussianActor",
]
