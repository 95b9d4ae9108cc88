"""The evaluation policy of the off-policy agents: :func:`make_off_policy_policy`.

It encodes (and, given the training carry, normalises) raw env observations the way the
loop did, lets the agent pick actions, and maps continuous ones from the agents' ``[-1, 1]``
range to the base env's ``Box``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from envs.core import Environment
from envs.spaces import Box
from jaxrl.agents.off_policy.config import OffPolicyConfig
from jaxrl.agents.off_policy.loop import OffPolicyCarry
from jaxrl.agents.spaces import encode_obs
from jaxrl.algorithms import Act, acting_params
from jaxrl.running_stats import normalize


def make_off_policy_policy(
    config: OffPolicyConfig,
    env: Environment,
    env_params: Any,
    params: Callable[[Any], Any],
    select: Callable[[Any, jax.Array, jax.Array | None], jax.Array],
) -> Act:
    """Evaluation policy ``act(carry_or_params, obs, key=None) -> action`` on the base env.

    ``params(learner)`` gives the agent's trainable parameters (as ``OffPolicyAgent.params``);
    ``select(params, obs, key)`` picks actions from encoded (and normalised) observations;
    continuous actions in ``[-1, 1]`` are mapped to the base env's ``Box``. Pass the
    :class:`OffPolicyCarry` (its running statistics normalise ``obs``) or the parameters
    (``Trainer.params(carry)``; only without ``normalize_observations``). ``obs`` is a raw env
    observation ``[*obs_shape]`` or a batch ``[B, *obs_shape]``.
    """
    space = env.action_space(env_params)
    obs_space = env.observation_space(env_params)
    carry_required = (
        "normalize_observations=True (the carry holds the running observation statistics)"
        if config.normalize_observations
        else None
    )

    def carry_params(carry: OffPolicyCarry) -> Any:
        return params(carry.learner)

    def act(carry_or_params: Any, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        trained = acting_params(carry_or_params, OffPolicyCarry, carry_params, carry_required)
        obs = encode_obs(obs_space, obs)
        if config.normalize_observations:  # then carry_or_params is the carry
            obs = normalize(carry_or_params.obs_stats, obs)
        action = select(trained, obs, key)
        if isinstance(space, Box):
            low = jnp.asarray(space.low, jnp.float32)
            high = jnp.asarray(space.high, jnp.float32)
            action = low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)
        return action

    return act


__all__ = ["make_off_policy_policy"]
