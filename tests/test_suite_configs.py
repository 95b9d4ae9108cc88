"""The classic-control suite's configs: every pair validates, builds a Trainer, and its first
update traces (every pair, ``jax.eval_shape``) and runs (three pairs, jit) -- no learning is
checked here (that is the suite's job)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from experiments.classic_control import suite
from experiments.classic_control.configs import (
    AGENTS,
    CONTINUOUS_ENVS,
    DISCRETE_ENVS,
    SUITE,
    env_steps_budget,
    get_entry,
    select,
)
from jaxrl.algorithms import get_algorithm

ENTRIES = list(SUITE.values())
IDS = [f"{e.agent}-{e.env}" for e in ENTRIES]


def _steps_per_update(config) -> int:
    """Env steps one update adds (REINFORCE: at most; it counts steps inside episodes)."""
    if hasattr(config, "steps_per_update"):  # off-policy
        return config.steps_per_update
    if hasattr(config, "rollout_length"):  # A2C, PPO
        return config.batch_size
    return config.num_envs * config.max_episode_steps  # REINFORCE


def test_suite_covers_the_issue_pairs():
    pairs = set(SUITE)
    for agent in ("ppo", "a2c", "reinforce", "dqn"):
        assert {(agent, "CartPole-v1"), (agent, "Acrobot-v1")} <= pairs
    assert ("dqn", "MountainCar-v0") in pairs
    assert {("pqn", e) for e in DISCRETE_ENVS} <= pairs
    for agent in ("ppo", "ddpg", "td3", "sac"):
        assert {(agent, "Pendulum-v1"), (agent, "MountainCarContinuous-v0")} <= pairs
    assert {a for a, _ in pairs} == set(AGENTS)
    assert {e for _, e in pairs} == set(DISCRETE_ENVS + CONTINUOUS_ENVS)
    assert get_entry("ppo", "CartPole-v1").target == 475
    assert get_entry("dqn", "CartPole-v1").target == 450
    assert get_entry("sac", "Pendulum-v1").target == -200
    assert get_entry("td3", "Pendulum-v1").target == -200
    pqn_targets = {e: get_entry("pqn", e).target for e in DISCRETE_ENVS}
    assert pqn_targets == {"CartPole-v1": 475, "Acrobot-v1": -100, "MountainCar-v0": -160}


@pytest.mark.parametrize("entry", ENTRIES, ids=IDS)
def test_configs_validate_and_budgets(entry):
    algorithm = get_algorithm(entry.agent)
    for config in (entry.config, entry.quick):
        assert isinstance(config, algorithm.config_cls)
        assert dataclasses.replace(config) == config  # __post_init__ accepts it again
    assert env_steps_budget(entry.quick) < env_steps_budget(entry.config)
    # quick differs from full only in the budget fields
    budget = {"total_timesteps", "total_episodes", "learning_starts"}
    diff = {
        f.name
        for f in dataclasses.fields(entry.config)
        if getattr(entry.config, f.name) != getattr(entry.quick, f.name)
    }
    assert diff <= budget, diff
    limits = {("ppo", "CartPole-v1"): 500_000, ("dqn", "CartPole-v1"): 500_000}
    limits |= {("sac", "Pendulum-v1"): 100_000, ("td3", "Pendulum-v1"): 100_000}
    limits |= {("pqn", e): 500_000 for e in DISCRETE_ENVS}
    if (entry.agent, entry.env) in limits:  # the issue's budgets for its targets
        assert entry.budget <= limits[(entry.agent, entry.env)]


@pytest.mark.parametrize("entry", ENTRIES, ids=IDS)
def test_first_update_traces_for_every_pair(entry):
    """The real (full-budget) config's init + first update, abstractly (no compilation)."""
    env, params = envs.make(entry.env)
    algorithm = get_algorithm(entry.agent)
    trainer = algorithm.make_train(entry.config, env, params)
    assert trainer.num_updates == entry.config.num_updates
    carry = jax.eval_shape(trainer.init, jax.random.key(0))
    new_carry, metrics = jax.eval_shape(trainer.update, carry)
    assert jax.tree.structure(new_carry) == jax.tree.structure(carry)
    for name in ("env_steps", "episode_return"):
        assert metrics[name].shape == ()
    act = algorithm.module.make_policy(entry.config, env, params)
    obs = jax.ShapeDtypeStruct(env.observation_space(params).shape, jnp.float32)
    action = jax.eval_shape(act, new_carry, obs)
    assert action.shape == tuple(env.action_space(params).shape)


# Compiling an update costs seconds of CPU each, so only one on-policy, one discrete and one
# continuous off-policy pair actually run (jit) init + the first update of their quick config.
RUN = [("a2c", "Acrobot-v1"), ("dqn", "MountainCar-v0"), ("sac", "Pendulum-v1")]


@pytest.mark.parametrize("agent,env_name", RUN)
def test_first_update_runs(agent, env_name):
    entry = get_entry(agent, env_name)
    env, params = envs.make(env_name)
    trainer = get_algorithm(agent).make_train(entry.quick, env, params)
    carry, metrics = jax.jit(lambda k: trainer.update(trainer.init(k)))(jax.random.key(0))
    steps = int(metrics["env_steps"])
    if agent == "reinforce":
        assert 0 < steps <= _steps_per_update(entry.quick)
    else:
        assert steps == _steps_per_update(entry.quick)
    ret = float(metrics["episode_return"])
    assert np.isnan(ret) or np.isfinite(ret)
    for leaf in jax.tree.leaves(carry):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert np.all(np.isfinite(np.asarray(leaf)))


def test_select_and_errors():
    assert [e.agent for e in select(envs=["Pendulum-v1"])] == ["ppo", "ddpg", "td3", "sac"]
    assert {e.env for e in select(agents=["dqn"])} == {
        "CartPole-v1",
        "Acrobot-v1",
        "MountainCar-v0",
    }
    with pytest.raises(ValueError, match="Unknown agent 'ppo2'"):
        select(agents=["ppo2"])
    with pytest.raises(ValueError, match="Unknown env"):
        select(envs=["Pong-v5"])
    with pytest.raises(ValueError, match="not a suite pair"):
        get_entry("sac", "CartPole-v1")
    with pytest.raises(ValueError, match="No suite pair"):
        select(agents=["sac"], envs=["CartPole-v1"])


def test_bin_curves_hand_computed():
    steps = np.array([[10, 20, 30, 40, 50]])
    ret = np.array([[1.0, np.nan, 3.0, np.nan, np.nan]])
    update, s, r = suite.bin_curves(steps, ret, points=2)  # bins [0, 1, 2] and [3, 4]
    np.testing.assert_array_equal(update, [3, 5])
    np.testing.assert_array_equal(s, [[30, 50]])
    np.testing.assert_array_equal(r[:, 0], [2.0])
    assert np.isnan(r[0, 1])
    update, _, r = suite.bin_curves(steps, ret, points=10)  # more points than updates
    np.testing.assert_array_equal(update, [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(r, ret)


def test_forward_fill():
    x = np.array([[np.nan, 1.0, np.nan, 3.0, np.nan], [2.0, np.nan, np.nan, np.nan, 5.0]])
    expected = np.array([[np.nan, 1.0, 1.0, 3.0, 3.0], [2.0, 2.0, 2.0, 2.0, 5.0]])
    np.testing.assert_array_equal(suite.forward_fill(x), expected)


def test_summary_statistics_of_a_fake_result():
    entry = get_entry("ppo", "CartPole-v1")
    eval_return = np.array([[500.0, 500.0], [400.0, 420.0], [480.0, 480.0]])  # [S=3, E=2]
    values = {
        "env_steps": np.tile(np.array([100, 200]), (3, 1)),
        "episode_return": np.array([[10.0, 20.0], [np.nan, 30.0], [np.nan, np.nan]]),
        "eval_return": eval_return,
        "eval_length": eval_return.astype(np.int32),
    }
    result = suite.PairResult(entry, entry.config, 3, values, wall_seconds=5.0, compile_seconds=3.0)
    s = suite.summarize(result, fraction=0.5)
    np.testing.assert_allclose(s["eval"]["per_seed"], [500.0, 410.0, 480.0])
    assert s["eval"]["mean"] == pytest.approx(1390.0 / 3)
    assert s["eval"]["ci95"][0] <= s["eval"]["mean"] <= s["eval"]["ci95"][1]
    assert s["train_final_return"]["per_seed"] == [20.0, 30.0, None]
    assert s["reached_target"] is False  # 463.3 < 475
    assert s["env_steps"] == 200 and s["run_seconds"] == pytest.approx(2.0)
    assert s["env_steps_per_second"] == pytest.approx(600 / 2.0)
    table = suite.markdown_table([s])
    assert "| ppo | CartPole-v1 | 3 | 200 | 463.3 [" in table and "475 ✗" in table
