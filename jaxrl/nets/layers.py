"""Torsos shared by every network of the library (flax.linen).

Torsos map observations to features: :class:`MLP` for vectors, :class:`CNN` for images
(``[H, W, C]``); :func:`torso_for` picks one from the observation shape. Every module names
its activation by a string, one of :data:`ACTIVATIONS` (the convention of the learners'
configs), resolved by :func:`activation_fn`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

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


class MLP(nn.Module):
    """Fully connected torso: ``[..., D] -> [..., hidden[-1]]``."""

    hidden: Sequence[int] = (64, 64)
    activation: str = "tanh"  # a name in ACTIVATIONS
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = x.reshape(x.shape[:-1] + (-1,)) if x.ndim else x[None]
        for width in self.hidden:
            x = nn.Dense(width, kernel_init=orthogonal())(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = activation_fn(self.activation)(x)
        return x


class CNN(nn.Module):
    """Small convolutional torso for image observations ``[..., H, W, C] -> [..., F]``."""

    channels: Sequence[int] = (16, 32)
    kernel_sizes: Sequence[int] = (3, 3)
    strides: Sequence[int] = (1, 1)
    dense: int = 128
    activation: str = "relu"  # a name in ACTIVATIONS

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = activation_fn(self.activation)
        batch_shape = x.shape[:-3]
        x = x.reshape((-1,) + x.shape[-3:]).astype(jnp.float32)
        for c, k, s in zip(self.channels, self.kernel_sizes, self.strides, strict=True):
            x = act(nn.Conv(c, (k, k), (s, s), kernel_init=orthogonal())(x))
        x = x.reshape((x.shape[0], -1))
        x = act(nn.Dense(self.dense, kernel_init=orthogonal())(x))
        return x.reshape(batch_shape + (self.dense,))


def torso_for(
    obs_shape: tuple[int, ...],
    hidden: Sequence[int] = (64, 64),
    activation: str = "tanh",
) -> nn.Module:
    """An :class:`MLP` for vector observations (rank <= 1), a :class:`CNN` for images (rank 3)."""
    if len(obs_shape) <= 1:
        return MLP(hidden=tuple(hidden), activation=activation)
    if len(obs_shape) == 3:
        return CNN()
    raise ValueError(f"No torso for observation shape {obs_shape}: expected rank 0, 1 or 3")


__all__ = ["ACTIVATIONS", "CNN", "MLP", "Activation", "activation_fn", "orthogonal", "torso_for"]
