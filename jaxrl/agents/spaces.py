"""How the deep agents see an env's spaces: one observation encoding for every learner.

* :func:`encode_obs` is the single observation-encoding step of the on-policy rollouts and
  the off-policy loop alike: ``Discrete`` observations become one-hot ``float32`` vectors
  ``[n]`` (so a tabular env such as ``FrozenLake-v1`` feeds an MLP), everything else is
  cast to ``float32``. :func:`encoded_obs_shape` is the shape networks are built for.
* :func:`env_action` clips actions to a ``Box``'s bounds before they reach the env;
  :func:`check_action_space` and :func:`network_obs_shape` reject spaces a learner cannot
  handle with a ``ValueError`` naming it.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from envs.core import Environment
from envs.spaces import Box, Discrete, Space


def encoded_obs_shape(space: Space) -> tuple[int, ...]:
    """Shape of :func:`encode_obs` of one observation: ``(n,)`` for ``Discrete(n)``."""
    return (int(space.n),) if isinstance(space, Discrete) else tuple(space.shape)


def network_obs_shape(space: Space, agent: str) -> tuple[int, ...]:
    """:func:`encoded_obs_shape`, which networks are built for; ``ValueError`` naming ``agent``
    unless it is a vector (rank 1) or an image (rank 3, ``[H, W, C]``)."""
    shape = encoded_obs_shape(space)
    if len(shape) not in (1, 3):
        raise ValueError(
            f"{agent} needs vector (rank 1) or image (rank 3) observations, got {space!r}"
        )
    return shape


def obs_shape(env: Environment, env_params: Any, agent: str = "this learner") -> tuple[int, ...]:
    """:func:`network_obs_shape` of ``env``'s observation space."""
    return network_obs_shape(env.observation_space(env_params), agent)


def check_action_space(env: Environment, env_params: Any, agent: str, kind: type) -> Space:
    """The base env's action space; ``ValueError`` unless it is a ``kind`` space."""
    space = env.action_space(env_params)
    if not isinstance(space, kind):
        need = "discrete (Discrete)" if kind is Discrete else "continuous (Box)"
        raise ValueError(
            f"{agent} needs a {need} action space, but {env.name} has {type(space).__name__}"
        )
    return space


def encode_obs(space: Space, obs: jax.Array) -> jax.Array:
    """One-hot for ``Discrete`` observations, float32 otherwise (any leading batch axes):
    ``[..., *space.shape] -> [..., *encoded_obs_shape(space)]``."""
    if isinstance(space, Discrete):
        return jax.nn.one_hot(obs, int(space.n), dtype=jnp.float32)
    return jnp.asarray(obs, jnp.float32)


def env_action(space: Space, action: jax.Array) -> jax.Array:
    """Action as sent to the env: clipped to a ``Box``'s bounds (log-probs use the raw one)."""
    if isinstance(space, Box):
        return jnp.clip(action, jnp.asarray(space.low, action.dtype), space.high)
    return action


__all__ = [
    "check_action_space",
    "encode_obs",
    "encoded_obs_shape",
    "env_action",
    "network_obs_shape",
    "obs_shape",
]
