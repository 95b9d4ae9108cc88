"""Evaluate a learned table: roll out its greedy policy through the env protocol."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from envs.core import Environment


class Rollout(NamedTuple):
    states: jax.Array  # [T + 1] int32 states visited (padded with the last one)
    actions: jax.Array  # [T] int32 actions taken (-1 after the end)
    episode_return: jax.Array  # [] undiscounted return
    length: jax.Array  # [] int32 steps until termination (T if it never terminated)
    terminated: jax.Array  # [] bool: reached a terminal state within T steps


def greedy_rollout(
    env: Environment, env_params: Any, q: jax.Array, key: jax.Array, max_steps: int = 1000
) -> Rollout:
    """One episode of ``argmax_a q[s, a]`` (ties to the lowest index), at most ``max_steps``.

    The env's own time limit is ignored (``truncated`` does not stop the rollout), so a
    policy that never reaches a terminal state shows ``terminated=False, length=max_steps``.
    """
    k_reset, k_steps = jax.random.split(key)
    s0, state = env.reset(k_reset, env_params)
    s0 = jnp.asarray(s0, jnp.int32)

    def body(carry, k):
        s, state, done, ret, length = carry
        a = jnp.argmax(q[s]).astype(jnp.int32)
        s2, state2, r, terminated, _, _ = env.step(k, state, a, env_params)
        s2 = jnp.where(done, s, jnp.asarray(s2, jnp.int32))
        state2 = jax.tree.map(lambda new, old: jnp.where(done, old, new), state2, state)
        ret = ret + jnp.where(done, 0.0, r)
        length = length + (~done).astype(jnp.int32)
        out = (s2, jnp.where(done, -1, a))
        return (s2, state2, done | terminated, ret, length), out

    init = (s0, state, jnp.zeros((), bool), jnp.zeros((), q.dtype), jnp.zeros((), jnp.int32))
    (_, _, done, ret, length), (states, actions) = jax.lax.scan(
        body, init, jax.random.split(k_steps, max_steps)
    )
    return Rollout(jnp.concatenate([s0[None], states]), actions, ret, length, done)


__all__ = ["Rollout", "greedy_rollout"]
