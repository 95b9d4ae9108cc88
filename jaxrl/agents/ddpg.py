"""DDPG (Lillicrap et al., 2016): deterministic actor, one Q critic, Gaussian exploration.

The critic regresses onto ``r + gamma (1 - terminated) Q'(s', mu'(s'))``; the actor ascends
``Q(s, mu(s))`` (the deterministic policy gradient ``grad_theta Q(s, mu_theta(s))``, Silver et
al., 2014) every ``policy_delay`` updates (1 in the paper, 2 in CleanRL), and both targets move
by Polyak averaging with ``tau``. It is the deterministic actor-critic learner of
:mod:`jaxrl.agents.td3` with one critic and no target-policy smoothing.

The trained actor parameters are ``carry.learner.actor_params`` (a ``TD3State``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from envs.core import Environment
from jaxrl.agents.off_policy import OffPolicyConfig
from jaxrl.agents.td3 import (
    DeterministicSettings,
    make_deterministic_policy,
    make_deterministic_train,
)
from jaxrl.config import check_positive_int, check_range
from jaxrl.training import Trainer


@dataclasses.dataclass(frozen=True)
class DDPGConfig(OffPolicyConfig):
    """DDPG settings. Numeric (vmappable): ``learning_rate``, ``gamma``, ``tau``,
    ``exploration_noise``, ``reward_scaling``."""

    learning_starts: int = 25_000
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise (in [-1, 1] units)
    policy_delay: int = 1  # critic updates per actor (and target) update

    def __post_init__(self):
        super().__post_init__()
        check_range("exploration_noise", self.exploration_noise, 0.0)
        check_positive_int("policy_delay", self.policy_delay)


def make_train(config: DDPGConfig, env: Environment, env_params: Any) -> Trainer:
    """DDPG trainer on the base env ``env`` (``Box`` actions); see :mod:`off_policy`."""
    settings = DeterministicSettings(
        gamma=config.gamma,
        tau=config.tau,
        exploration_noise=config.exploration_noise,
        policy_noise=0.0,
        noise_clip=0.0,
        policy_delay=config.policy_delay,
    )
    return make_deterministic_train(
        config, env, env_params, name="DDPG", num_critics=1, settings=settings
    )


def make_policy(config: DDPGConfig, env: Environment, env_params: Any):
    """``act(params_or_carry, obs, key=None)``: ``mu(obs)`` when ``key`` is None, else with
    exploration noise; actions in the base env's bounds. Params: ``Trainer.params(carry)``
    (an ``ActorCriticParams``)."""
    return make_deterministic_policy(
        config, env, env_params, name="DDPG", exploration_noise=config.exploration_noise
    )


__all__ = ["DDPGConfig", "make_policy", "make_train"]
