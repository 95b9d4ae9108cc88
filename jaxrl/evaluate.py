"""Policy evaluation by rollouts: mean undiscounted return over parallel episodes.

``act(obs, key) -> action`` is any policy on single observations (e.g. a trained agent's
``make_policy`` output with its parameters bound). Episodes run in parallel (``vmap``) for at
most ``max_steps`` steps; each stops counting at its first ``terminated or truncated``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from envs.core import Environment


class EvalResult(NamedTuple):
    returns: jax.Array  # [num_episodes] undiscounted episode returns
    lengths: jax.Array  # [num_episodes] episode lengths (capped at max_steps)


def evaluate(
    act: Callable[[jax.Array, jax.Array], jax.Array],
    env: Environment,
    env_params: Any,
    key: jax.Array,
    num_episodes: int = 16,
    max_steps: int = 1000,
) -> EvalResult:
    """Roll out ``num_episodes`` episodes of ``act`` on ``env`` (pure; jit/vmap-able)."""
    if num_episodes < 1 or max_steps < 1:
        raise ValueError(
            f"num_episodes and max_steps must be >= 1, got {num_episodes}, {max_steps}"
        )

    def episode(key):
        reset_key, loop_key = jax.random.split(key)
        obs, state = env.reset(reset_key, env_params)

        def step(carry, step_key):
            obs, state, ret, length, done = carry
            act_key, env_key = jax.random.split(step_key)
            action = act(obs, act_key)
            obs, state, reward, terminated, truncated, _ = env.step(
                env_key, state, action, env_params
            )
            ret = ret + jnp.where(done, 0.0, reward)
            length = length + jnp.where(done, 0, 1)
            done = done | terminated | truncated
            return (obs, state, ret, length, done), None

        init = (obs, state, jnp.zeros(()), jnp.zeros((), jnp.int32), jnp.zeros((), bool))
        (_, _, ret, length, _), _ = jax.lax.scan(step, init, jax.random.split(loop_key, max_steps))
        return ret, length

    returns, lengths = jax.vmap(episode)(jax.random.split(key, num_episodes))
    return EvalResult(returns, lengths)


__all__ = ["EvalResult", "evaluate"]
