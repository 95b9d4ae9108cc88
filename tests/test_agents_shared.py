"""The pieces the learners share instead of copies: ActorCriticConfig (A2C/PPO fields),
UpdateBudget (num_updates and its check), the on-policy loop behind each on-policy module's
make_train/make_policy, the off-policy continuous-control explore/select, and the one
carry-or-params switch of every policy."""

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
from jaxrl.agents.off_policy import OffPolicyConfig, continuous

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
def test_on_policy_entry_points_are_the_modules_own_functions(module):
    for fn in (module.make_train, module.make_policy):
        assert fn.__module__ == module.__name__
        assert fn.__qualname__ == fn.__name__  # module-level: tracebacks and help() are true
        assert fn.__doc__
    assert module.make_policy.__doc__.startswith("``act(carry_or_params, obs, key=None)")


def test_on_policy_make_train_is_the_shared_loop_of_the_agent():
    config = a2c.A2CConfig(num_envs=2, unroll_length=4, total_timesteps=16, hidden_sizes=(8,))
    trainer = a2c.make_train(config, CARTPOLE, CARTPOLE_PARAMS)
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
    act = a2c.make_policy(config, CARTPOLE)  # env_params defaults to the env's
    loop_act = ro.make_on_policy_policy(a2c.a2c_agent, config, CARTPOLE)
    assert int(act(carry, obs)) == int(loop_act(carry, obs)) == int(act(carry.params, obs))


class _State(NamedTuple):
    actor_params: Any
    critic_params: Any


def test_off_policy_continuous_agents_explore_with_their_select():
    def select(params: continuous.ActorCriticParams, obs, key):
        return params.actor * obs + (0.0 if key is None else jax.random.uniform(key))

    state, obs, key = _State(jnp.float32(2.0), None), jnp.arange(3.0), jax.random.key(0)
    action, metrics = continuous.explore(select, state, obs, key, jnp.int32(5))
    assert metrics == {}
    np.testing.assert_array_equal(action, 2.0 * obs + jax.random.uniform(key))
    assert sac.make_policy.__module__ == "jaxrl.agents.sac"


def test_every_family_asks_for_the_carry_in_one_words():
    """The carry-or-params switch is one helper: bare params where the carry is needed (the
    observation statistics live in it) are refused the same way on and off policy."""
    pendulum, pendulum_params = envs.make("Pendulum-v1")
    acts = [
        ppo.make_policy(ppo.PPOConfig(normalize_observations=True), CARTPOLE, CARTPOLE_PARAMS),
        sac.make_policy(sac.SACConfig(normalize_observations=True), pendulum, pendulum_params),
    ]
    for act in acts:
        with pytest.raises(ValueError, match="normalize_observations=True .*: pass the training"):
            act({}, jnp.zeros(3))
