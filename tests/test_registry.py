"""The learner registry: one ``make_train(config, env, env_params)`` and one
``make_policy(config, env, env_params) -> act(carry_or_params, obs, key=None)`` per learner;
``trainer.params(carry)`` gives parameters ``act`` accepts in place of the carry."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl import tabular
from jaxrl.algorithms import algorithm_names, get_algorithm

# The learners of jaxrl.agents / jaxrl.tabular checked here, each on a small env:
# FrozenLake (Discrete observations, one-hot encoded for the deep learners), CartPole or
# Pendulum.
LAKE = ("FrozenLake-v1", {"is_slippery": False})
CARTPOLE = ("CartPole-v1", {})
PENDULUM = ("Pendulum-v1", {})
LEARNERS = {
    "tabular": LAKE,
    "reinforce": LAKE,
    "a2c": LAKE,
    "ppo": LAKE,
    "dqn": LAKE,
    "pqn": CARTPOLE,
    "ddpg": PENDULUM,
    "td3": PENDULUM,
    "sac": PENDULUM,
}


def test_registry_has_both_constructors_for_every_learner():
    assert set(LEARNERS) <= set(algorithm_names())
    for name in algorithm_names():
        alg = get_algorithm(name)
        assert alg.make_train is alg.module.make_train
        assert alg.make_policy is alg.module.make_policy
        assert isinstance(alg.config_cls(), alg.config_cls)
    with pytest.raises(ValueError, match="Did you mean 'ppo'"):
        get_algorithm("ppo2")


def test_tabular_make_train_takes_config_first():
    env, params = envs.make("FrozenLake-v1")
    assert get_algorithm("tabular").make_train is tabular.make_train
    trainer = tabular.make_train(tabular.TabularConfig(num_episodes=3), env, params)
    assert trainer.num_updates == 3
    with pytest.raises(ValueError, match=r"make_train\(config, env, env_params\)"):
        tabular.make_train(env, params, tabular.TabularConfig())


# Small networks and buffers (fields a config lacks are ignored): what is checked is the
# call signatures and the params/carry equivalence, not the default sizes.
SMALL = dict(hidden_sizes=(8,), buffer_size=64, batch_size=8, num_envs=2, learning_starts=16)


def _small(config_cls):
    fields = {f.name for f in dataclasses.fields(config_cls)}
    return config_cls(**{k: v for k, v in SMALL.items() if k in fields})


@pytest.mark.parametrize("name", list(LEARNERS))
def test_policy_acts_with_carry_or_trainer_params(name):
    env_name, kwargs = LEARNERS[name]
    env, params = envs.make(env_name, **kwargs)
    alg = get_algorithm(name)
    config = _small(alg.config_cls)
    trainer = alg.make_train(config, env, params)
    act = alg.make_policy(config, env, params)

    @jax.jit  # init and act's four call signatures in one program (eager ops compile one by one)
    def init_and_act(key):
        carry = trainer.init(key)
        trained = trainer.params(carry)
        obs = jax.vmap(lambda k: env.reset(k, params)[0])(jax.random.split(jax.random.key(1), 5))
        greedy = act(carry, obs)
        by_params = act(trained, obs)  # params in place of the carry
        sampled = act(carry, obs, jax.random.key(2))
        single = act(carry, obs[0])  # unbatched observations too
        return trained, greedy, by_params, sampled, single

    trained, greedy, by_params, sampled, single = init_and_act(jax.random.key(0))
    leaves = [x for x in jax.tree.leaves(trained) if jnp.issubdtype(x.dtype, jnp.floating)]
    assert leaves and all(bool(jnp.all(jnp.isfinite(x))) for x in leaves)
    np.testing.assert_array_equal(greedy, by_params)
    space = env.action_space(params)
    assert greedy.shape == sampled.shape == (5, *space.shape)
    assert all(bool(space.contains(a)) for a in list(greedy) + list(sampled))
    np.testing.assert_array_equal(single, greedy[0])
