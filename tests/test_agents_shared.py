"""The pieces the learners share instead of copies: ActorCriticConfig (A2C/PPO fields),
UpdateBudget (num_updates and its check), on_policy_learner (make_train/make_policy of an
on-policy module) and the off-policy actor-critic explore/select."""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl.agents import a2c, dqn, ppo, pqn, reinforce, sac
from jaxrl.agents import on_policy as ro
from jaxrl.agents.budget import UpdateBudget
from jaxrl.agents.off_policy import OffPolicyConfig, actor_critic

CARTPOLE, CARTPOLE_PARAMS = envs.make("CartPole-v1")


def _names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def test_actor_critic_config_fields_are_declared_once():
    shared = _names(ro.ActorCriticConfig)
    assert _names(a2c.A2CConfig) == shared
    assert _names(ppo.PPOConfig)[: len(shared)] == shared
    assert issubclass(a2c.A2CConfig, ro.ActorCriticConfig)
    assert issubclass(ppo.PPOConfig, ro.ActorCriticConfig)
    a, p = a2c.A2CConfig(), ppo.PPOConfig()
    assert (a.num_envs, a.unroll_length, a.total_timesteps, a.learning_rate) == (
        16,
        8,
        200_000,
        5e-4,
    )
    assert (p.num_envs, p.unroll_length, p.total_timesteps, p.learning_rate) == (
        4,
        128,
        500_000,
        1e-3,
    )
    assert (a.anneal_lr, a.normalize_advantages, p.anneal_lr, p.normalize_advantages) == (
        False,
        False,
        True,
        True,
    )
    with pytest.raises(ValueError, match="gae_lambda"):  # the shared checks run for both
        a2c.A2CConfig(gae_lambda=1.5)
    with pytest.raises(ValueError, match="gae_lambda"):
        ppo.PPOConfig(gae_lambda=1.5)


def test_update_budget_is_shared_by_on_and_off_policy_configs():
    for config in (ppo.PPOConfig(), a2c.A2CConfig(), pqn.PQNConfig(), dqn.DQNConfig()):
        assert isinstance(config, UpdateBudget)
        assert config.num_updates == config.total_timesteps // config.steps_per_update
    p = ppo.PPOConfig(num_envs=3, unroll_length=5, num_unrolls=2, num_minibatches=2)
    assert p.steps_per_update == p.batch_size == 30
    d = dqn.DQNConfig(num_envs=4, train_frequency=3, learning_starts=0, total_timesteps=100)
    assert (d.steps_per_update, d.num_updates) == (12, 8)
    with pytest.raises(
        ValueError, match=r"total_timesteps \(10\).*num_envs \* train_frequency = 12"
    ):
        OffPolicyConfig(num_envs=4, train_frequency=3, learning_starts=0, total_timesteps=10)


@pytest.mark.parametrize("module", [a2c, ppo, pqn, reinforce], ids=lambda m: m.__name__)
def test_on_policy_modules_get_their_entry_points_from_on_policy_learner(module):
    for fn in (module.make_train, module.make_policy):
        assert fn.__module__ == module.__name__
        assert fn.__doc__
    assert module.make_policy.__doc__.startswith("``act(carry_or_params, obs, key=None)")


def test_on_policy_learner_is_the_shared_loop_of_the_agent():
    config = a2c.A2CConfig(num_envs=2, unroll_length=4, total_timesteps=16, hidden_sizes=(8,))
    make_train, make_policy = ro.on_policy_learner(a2c.a2c_agent, "A2C", "doc.")
    assert "A2C" in make_train.__doc__ and make_policy.__doc__.endswith("of A2C: doc.")
    trainer = make_train(config, CARTPOLE, CARTPOLE_PARAMS)
    loop = ro.make_on_policy_train(a2c.a2c_agent, config, CARTPOLE, CARTPOLE_PARAMS)
    # One program runs both: XLA merges identical computations, so the pair costs one
    # compilation when the claim holds (and is compared like two programs when it does not).
    (carry, metrics), (carry_loop, metrics_loop) = jax.jit(lambda k: (trainer(k), loop(k)))(
        jax.random.key(0)
    )
    ours = jax.tree_util.tree_leaves((trainer.params(carry), metrics))
    theirs = jax.tree_util.tree_leaves((loop.params(carry_loop), metrics_loop))
    assert len(ours) == len(theirs)
    for x, y in zip(ours, theirs, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    obs = CARTPOLE.reset(jax.random.key(1), CARTPOLE_PARAMS)[0]
    act = make_policy(config, CARTPOLE)  # env_params defaults to the env's
    assert int(act(carry, obs)) == int(a2c.make_policy(config, CARTPOLE)(carry, obs))


class _State(NamedTuple):
    actor_params: Any
    critic_params: Any


def test_off_policy_actor_critic_explores_with_its_select():
    def select(params: actor_critic.ActorCriticParams, obs, key):
        return params.actor * obs + (0.0 if key is None else jax.random.uniform(key))

    state, obs, key = _State(jnp.float32(2.0), None), jnp.arange(3.0), jax.random.key(0)
    action, metrics = actor_critic.explore(select, state, obs, key, jnp.int32(5))
    assert metrics == {}
    np.testing.assert_array_equal(action, 2.0 * obs + jax.random.uniform(key))
    assert sac.make_policy.__module__ == "jaxrl.agents.sac"
