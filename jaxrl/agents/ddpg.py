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
from jaxrl.agents.td3 import (
    DeterministicConfig,
    deterministic_settings,
    make_deterministic_policy,
    make_deterministic_train,
)
from jaxrl.algorithms import Act
from jaxrl.config import document_fields
from jaxrl.training import Trainer


@document_fields
@dataclasses.dataclass(frozen=True)
class DDPGConfig(DeterministicConfig):
    """DDPG settings (:class:`~jaxrl.agents.td3.DeterministicConfig`: ``learning_starts``
    25,000, ``exploration_noise`` 0.1, ``policy_delay`` 1)."""


def make_train(config: DDPGConfig, env: Environment, env_params: Any) -> Trainer:
    """DDPG trainer on the base env ``env`` (``Box`` actions); see :mod:`off_policy`."""
    return make_deterministic_train(
        config, env, env_params, name="DDPG", num_critics=1, settings=deterministic_settings
    )


def make_policy(config: DDPGConfig, env: Environment, env_params: Any) -> Act:
    """``act(carry_or_params, obs, key=None)``: ``mu(obs)`` when ``key`` is None, else with
    exploration noise; actions in the base env's bounds. Params: ``Trainer.params(carry)``
    (an ``ActorCriticParams``)."""
    return make_deterministic_policy(config, env, env_params, name="DDPG")


__all__ = ["DDPGConfig", "make_policy", "make_train"]
