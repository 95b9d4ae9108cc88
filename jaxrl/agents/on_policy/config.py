"""Config pieces every on-policy learner shares.

:class:`RolloutBudget` derives the sizes of a run (``steps_per_update``, ``batch_size``,
``minibatch_size``, ``num_updates``) for the frozen config dataclasses; :func:`check_common_fields` is the start
of their ``__post_init__``; :func:`check_policy_env` checks an env against a policy-gradient
config (REINFORCE, A2C, PPO); :func:`policy_distribution` reads a config's continuous policy
(``"gaussian"`` unless it has a ``policy_distribution`` field, which only PPO has).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.core import Environment
from envs.spaces import Discrete, Space
from jaxrl.agents.budget import UpdateBudget
from jaxrl.agents.on_policy.rollout import check_spaces
from jaxrl.config import (
    check_choice,
    check_finite_fields,
    check_hidden_sizes,
    check_positive_int,
    check_range,
)
from jaxrl.nets import ACTIVATIONS, POLICY_DISTRIBUTIONS


class RolloutBudget(UpdateBudget):
    """Derived sizes of an on-policy config with ``num_envs``, ``rollout_length``,
    ``total_timesteps`` and ``num_minibatches`` (a mixin of the frozen config dataclasses;
    ``num_updates`` and ``check_budget`` from :class:`~jaxrl.agents.budget.UpdateBudget`)."""

    @property
    def batch_size(self) -> int:
        """Transitions per update (per replica): ``num_envs * rollout_length``."""
        return self.num_envs * self.rollout_length

    # An on-policy update learns from every env step it collects.
    steps_per_update = batch_size

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches


def check_common_fields(config: Any, positive_ints: tuple[str, ...]) -> None:
    """The ``__post_init__`` checks every on-policy config starts with: finite numbers, the
    positive ints ``positive_ints``, ``learning_rate > 0``, ``0 <= gamma <= 1``, a known
    ``activation`` and a tuple of ``hidden_sizes`` (traced sweep values are skipped; sweeps
    validate grid points concretely)."""
    check_finite_fields(config)
    for name in positive_ints:
        check_positive_int(name, getattr(config, name))
    check_range("learning_rate", config.learning_rate, 0.0, low_open=True)
    check_range("gamma", config.gamma, 0.0, 1.0)
    check_choice("activation", config.activation, tuple(ACTIVATIONS))
    check_hidden_sizes("hidden_sizes", config.hidden_sizes)


def check_init_log_std(config: Any) -> None:
    """``init_log_std`` (the Gaussian policy's initial log-std) is ``None`` or in [-20, 5]."""
    if config.init_log_std is not None:
        check_range("init_log_std", config.init_log_std, -20.0, 5.0)


def policy_distribution(config: Any) -> str:
    """``config.policy_distribution``; ``"gaussian"`` for configs without the field."""
    return getattr(config, "policy_distribution", "gaussian")


def check_policy_distribution(config: Any) -> None:
    """``policy_distribution`` is one of :data:`~jaxrl.nets.POLICY_DISTRIBUTIONS`;
    ``"tanh_normal"`` (state-dependent scale) takes no ``init_log_std``."""
    check_choice("policy_distribution", config.policy_distribution, POLICY_DISTRIBUTIONS)
    if config.policy_distribution == "tanh_normal" and config.init_log_std is not None:
        raise ValueError(
            "init_log_std is for policy_distribution='gaussian'; 'tanh_normal' has a "
            "state-dependent scale (leave init_log_std None)"
        )


def check_policy_env(
    config: Any, env: Environment, env_params: Any, agent: str
) -> tuple[Space, Space]:
    """The env's ``(observation_space, action_space)`` for a policy-gradient ``config``;
    ``ValueError`` for unsupported spaces and for ``init_log_std`` or a non-Gaussian
    ``policy_distribution`` with discrete actions."""
    obs_space, act_space = check_spaces(env, env_params, agent)
    if isinstance(act_space, Discrete) and config.init_log_std is not None:
        raise ValueError(
            f"init_log_std is for continuous (Box) action spaces; {env.name} has {act_space!r}"
        )
    distribution = policy_distribution(config)
    if isinstance(act_space, Discrete) and distribution != "gaussian":
        raise ValueError(
            f"policy_distribution={distribution!r} is for continuous (Box) action spaces; "
            f"{env.name} has {act_space!r}"
        )
    if distribution == "tanh_normal" and not _unit_box(act_space):
        raise ValueError(
            f"policy_distribution='tanh_normal' acts in [-1, 1]; {env.name}'s actions are in "
            f"[{np.min(act_space.low)}, {np.max(act_space.high)}]: wrap the env in "
            "envs.wrappers.RescaleAction (or use policy_distribution='gaussian')"
        )
    return obs_space, act_space


def _unit_box(space: Space) -> bool:
    """Every bound of the Box ``space`` is exactly -1 (low) and 1 (high)."""
    return bool(np.all(np.asarray(space.low) == -1.0) and np.all(np.asarray(space.high) == 1.0))


__all__ = [
    "RolloutBudget",
    "check_common_fields",
    "check_init_log_std",
    "check_policy_distribution",
    "check_policy_env",
    "policy_distribution",
]
