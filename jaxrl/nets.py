"""Network building blocks shared by every deep agent (flax.linen).

Torsos map observations to features: :class:`MLP` for vectors, :class:`CNN` for images
(``[H, W, C]``); :func:`torso_for` picks one from the observation shape. Heads (policies,
values, Q functions) are built on top of a torso and live in this module too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

Activation = Callable[[jax.Array], jax.Array]


def _orthogonal(scale: float = np.sqrt(2.0)) -> nn.initializers.Initializer:
    return nn.initializers.orthogonal(scale)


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


__all__ = ["CNN", "MLP", "torso_for"]
