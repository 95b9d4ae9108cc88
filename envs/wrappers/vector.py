"""Vectorisation: :class:`VecEnv` steps ``num_envs`` copies of an env with ``jax.vmap``.

It keeps the per-env spaces (like Gymnasium's ``single_observation_space``); wrappers outside it
see batched arrays and handle the extra leading axis.
"""

from __future__ import annotations

from typing import Any

import jax

from envs.core import Environment, StepResult
from envs.wrappers.base import Wrapper


class VecEnv(Wrapper):
    """``num_envs`` independent copies of ``env`` stepped together with ``jax.vmap``.

    ``reset(key)`` and ``step(key, ...)`` take ONE key and split it into ``num_envs``;
    ``action`` is ``[N, ...]`` and every output gains a leading ``[N]`` axis. ``params`` are
    shared by all copies (to vary physics per env, ``jax.vmap`` the wrapped env yourself with
    ``in_axes=0`` on params). ``observation_space`` / ``action_space`` are the per-env
    spaces; the batch size is ``self.num_envs``.
    """

    def __init__(self, env: Environment, num_envs: int):
        super().__init__(env)
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        self.num_envs = num_envs

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, Any]:
        params = self._params(params)
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.reset, in_axes=(0, None))(keys, params)

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        params = self._params(params)
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(keys, state, action, params)

    def __repr__(self) -> str:
        return f"VecEnv({self.env!r}, num_envs={self.num_envs})"


__all__ = ["VecEnv"]
