"""Advantage actor-critic (synchronous A2C; Mnih et al. 2016) with GAE, as a :class:`Trainer`.

Vanilla policy gradient with a learned critic: every update collects ``unroll_length``
steps in each of ``num_envs`` envs, computes GAE advantages (bootstrapping truncated steps
from ``V(final_obs)``, terminated ones from nothing) and takes ONE gradient step on

    -mean(A_t log pi(a_t|s_t)) + vf_coef * 0.5 mean((V(s_t) - G^lambda_t)^2) - ent_coef * H.

``gae_lambda = 1`` gives Monte-Carlo advantages within the rollout, ``0`` one-step TD
advantages. This is the one-epoch, one-minibatch, unclipped special case of
:mod:`jaxrl.agents.ppo`, and runs on the same agent
(:func:`jaxrl.agents.on_policy.actor_critic_agent`): the same networks, spaces,
observation normalisation, reward scaling, data-parallel ``pmean_axis`` semantics and carry
(trained parameters ``carry.params``, with ``carry.obs_stats`` when normalising).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax

from envs.core import Environment
from jaxrl.agents import on_policy
from jaxrl.algorithms import Act
from jaxrl.config import document_fields
from jaxrl.losses import policy_gradient_loss
from jaxrl.training import Metrics, Trainer


@document_fields
@dataclasses.dataclass(frozen=True)
class A2CConfig(on_policy.ActorCriticConfig):
    """A2C hyperparameters: the fields of :class:`~jaxrl.agents.on_policy.ActorCriticConfig`
    with its defaults (they learn CartPole-v1 in about 100k steps).
    """

    def __post_init__(self):
        super().__post_init__()
        self.check_budget("num_envs * unroll_length")

    @property
    def num_minibatches(self) -> int:
        """One minibatch: the whole batch (PPO's special case)."""
        return 1

    @property
    def update_epochs(self) -> int:
        """One gradient step per update (PPO's special case)."""
        return 1


def a2c_policy_term(
    log_prob: jax.Array, advantage: jax.Array, batch: on_policy.Batch, config: A2CConfig
) -> tuple[jax.Array, Metrics]:
    """The vanilla policy-gradient surrogate ``-mean(A_t log pi(a_t|s_t))``."""
    del batch, config
    return policy_gradient_loss(log_prob, advantage), {}


def a2c_loss(
    params: Any, network: Any, batch: on_policy.Batch, config: A2CConfig
) -> tuple[jax.Array, Metrics]:
    """Policy-gradient + ``vf_coef`` * value loss - ``ent_coef`` * entropy on the batch."""
    return on_policy.actor_critic_loss(
        a2c_policy_term, on_policy.squared_value_term, params, network, batch, config
    )


# A2C's update rule, (key, params, opt_state, batch, network, optimizer, config) ->
# (params, opt_state, metrics): one gradient step of a2c_loss on the whole batch.
a2c_update = on_policy.sgd_rule(a2c_loss, minibatches=False)


def a2c_agent(config: A2CConfig, env: Environment, env_params: Any) -> on_policy.OnPolicyAgent:
    """A2C's :class:`~jaxrl.agents.on_policy.OnPolicyAgent`."""
    return on_policy.actor_critic_agent(config, env, env_params, "A2C", a2c_update)


def make_train(config: A2CConfig, env: Environment, env_params: Any = None) -> Trainer:
    """A2C on the base env ``env`` (wrapped here with AutoReset/EpisodeStatistics/VecEnv):
    :func:`~jaxrl.agents.on_policy.make_on_policy_train` of :func:`a2c_agent`."""
    return on_policy.make_on_policy_train(a2c_agent, config, env, env_params)


def make_policy(config: A2CConfig, env: Environment, env_params: Any = None) -> Act:
    """``act(carry_or_params, obs, key=None) -> action`` of A2C: greedy when ``key`` is None,
    else a sample. Params: ``Trainer.params(carry)`` = ``carry.params``."""
    return on_policy.make_on_policy_policy(a2c_agent, config, env, env_params)


__all__ = [
    "A2CConfig",
    "a2c_agent",
    "a2c_loss",
    "a2c_policy_term",
    "a2c_update",
    "make_policy",
    "make_train",
]
