"""Network building blocks shared by every deep agent (flax.linen).

Torsos map observations to features: :class:`MLP` for vectors, :class:`CNN` for images
(``[H, W, C]``); :func:`torso_for` picks one from the observation shape. Heads wrap a torso
(passed as a submodule): :class:`CategoricalPolicy` and :class:`GaussianPolicy` return a
distribution from :mod:`jaxrl.distributions`, :class:`ValueNet` returns ``V(s)``;
:class:`ActorCritic` pairs a policy and a value network in one parameter tree, and
:func:`actor_critic_for` builds one from the observation shape and the action space.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from envs.spaces import Box, Discrete, Space
from jaxrl.distributions import Categorical, DiagGaussian

Activation = Callable[[jax.Array], jax.Array]


def orthogonal(scale: float = np.sqrt(2.0)) -> nn.initializers.Initializer:
    """Orthogonal initialiser (Saxe et al. 2014), Haar-distributed like flax's ``orthogonal``.

    Built from Gram-Schmidt (twice, for float32 accuracy) on a Gaussian matrix instead of
    ``jnp.linalg.qr``: on jaxlib 0.10 CPU a vmapped LAPACK QR fused with a following
    ``lax.scan`` (``jit(vmap(trainer))`` over seeds) can deadlock the XLA runtime. Columns
    get a positive ``diag(R)``, the same sign convention as flax.
    """

    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        n_rows, n_cols = int(np.prod(shape[:-1])), int(shape[-1])
        m, k = max(n_rows, n_cols), min(n_rows, n_cols)
        a = jax.random.normal(key, (m, k), jnp.float32)

        def column(j, q):
            v = jax.lax.dynamic_index_in_dim(a, j, axis=1, keepdims=False)
            for _ in range(2):
                v = v - q @ (q.T @ v)  # q's columns >= j are still zero
            return jax.lax.dynamic_update_index_in_dim(q, v / jnp.linalg.norm(v), j, axis=1)

        q = jax.lax.fori_loop(0, k, column, jnp.zeros((m, k), jnp.float32))
        q = q.T if n_rows < n_cols else q
        return (scale * q).reshape(tuple(shape)).astype(dtype)

    return init


_orthogonal = orthogonal


class MLP(nn.Module):
    """Fully connected torso: ``[..., D] -> [..., hidden[-1]]``."""

    hidden: Sequence[int] = (64, 64)
    activation: Activation = nn.tanh
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = x.reshape(x.shape[:-1] + (-1,)) if x.ndim else x[None]
        for width in self.hidden:
            x = nn.Dense(width, kernel_init=_orthogonal())(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = self.activation(x)
        return x


class CNN(nn.Module):
    """Small convolutional torso for image observations ``[..., H, W, C] -> [..., F]``."""

    channels: Sequence[int] = (16, 32)
    kernel_sizes: Sequence[int] = (3, 3)
    strides: Sequence[int] = (1, 1)
    dense: int = 128
    activation: Activation = nn.relu

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        batch_shape = x.shape[:-3]
        x = x.reshape((-1,) + x.shape[-3:]).astype(jnp.float32)
        for c, k, s in zip(self.channels, self.kernel_sizes, self.strides, strict=True):
            x = self.activation(nn.Conv(c, (k, k), (s, s), kernel_init=_orthogonal())(x))
        x = x.reshape((x.shape[0], -1))
        x = self.activation(nn.Dense(self.dense, kernel_init=_orthogonal())(x))
        return x.reshape(batch_shape + (self.dense,))


def torso_for(
    obs_shape: tuple[int, ...],
    hidden: Sequence[int] = (64, 64),
    activation: Activation = nn.tanh,
) -> nn.Module:
    """An :class:`MLP` for vector observations (rank <= 1), a :class:`CNN` for images (rank 3)."""
    if len(obs_shape) <= 1:
        return MLP(hidden=tuple(hidden), activation=activation)
    if len(obs_shape) == 3:
        return CNN()
    raise ValueError(f"No torso for observation shape {obs_shape}: expected rank 0, 1 or 3")


ACTIVATIONS: dict[str, Activation] = {
    "tanh": nn.tanh,
    "relu": nn.relu,
    "elu": nn.elu,
    "silu": nn.silu,
    "swish": nn.swish,
    "gelu": nn.gelu,
}


def activation_fn(name: str) -> Activation:
    """The activation called ``name`` (one of :data:`ACTIVATIONS`)."""
    if name not in ACTIVATIONS:
        raise ValueError(
            f"activation must be one of {', '.join(map(repr, ACTIVATIONS))}; got {name!r}"
        )
    return ACTIVATIONS[name]


class CategoricalPolicy(nn.Module):
    """``obs [..., *obs_shape] -> Categorical(logits [..., num_actions])``."""

    torso: nn.Module
    num_actions: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> Categorical:
        logits = nn.Dense(self.num_actions, kernel_init=_orthogonal(0.01))(self.torso(obs))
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
        mean = nn.Dense(self.action_dim, kernel_init=_orthogonal(0.01))(self.torso(obs))
        log_std = self.param(
            "log_std", nn.initializers.constant(self.init_log_std), (self.action_dim,)
        )
        return DiagGaussian(mean, jnp.broadcast_to(log_std, mean.shape))


class ValueNet(nn.Module):
    """``obs [..., *obs_shape] -> V(obs) [...]``."""

    torso: nn.Module

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return nn.Dense(1, kernel_init=_orthogonal(1.0))(self.torso(obs))[..., 0]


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
    activation: Activation = nn.tanh,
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
    activation: Activation = nn.tanh,
    init_log_std: float = 0.0,
) -> ActorCritic:
    """Policy from :func:`policy_for` plus a :class:`ValueNet`, each with its own torso."""
    policy = policy_for(action_space, obs_shape, hidden, activation, init_log_std)
    return ActorCritic(policy, ValueNet(torso_for(obs_shape, hidden, activation)))


__all__ = [
    "ACTIVATIONS",
    "CNN",
    "MLP",
    "ActorCritic",
    "CategoricalPolicy",
    "GaussianPolicy",
    "ValueNet",
    "activation_fn",
    "actor_critic_for",
    "orthogonal",
    "policy_for",
    "torso_for",
]
