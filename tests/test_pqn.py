"""PQN (jaxrl.agents.pqn): Q(lambda) targets against a Python loop, batch vs single seed,
segmented vs fused, config validation, the policy, a short CartPole learning run, the CLI."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl.agents import pqn
from jaxrl.agents.on_policy import Trajectory
from jaxrl.agents.pqn import PQNConfig, make_policy, make_train
from jaxrl.algorithms import get_algorithm
from jaxrl.evaluate import evaluate

TINY = PQNConfig(
    num_envs=4,
    rollout_len=8,
    num_minibatches=2,
    update_epochs=2,
    total_timesteps=4 * 8 * 3,
    hidden_sizes=(16,),
    learning_rate=1e-3,
)


@pytest.fixture(scope="module")
def cartpole():
    return envs.make("CartPole-v1")


# --------------------------------------------------------------------------- targets


def _reference_q_lambda(reward, next_q, terminated, truncated, gamma, lam):
    """Peng's Q(lambda) per env by a Python loop over ``t`` (backwards), one env at a time:
    ``G_t = r_t + gamma (1 - term_t) [(1 - l) max Q(s'_t) + l G_{t+1}]`` where ``l = 0`` at
    a truncation and at the segment's end, ``l = lambda`` otherwise."""
    T, N = reward.shape
    out = np.zeros((T, N))
    for n in range(N):
        g_next = 0.0
        for t in reversed(range(T)):
            v = next_q[t, n].max()
            lam_t = 0.0 if (truncated[t, n] or t == T - 1) else lam
            cont = 0.0 if terminated[t, n] else 1.0
            out[t, n] = reward[t, n] + gamma * cont * ((1 - lam_t) * v + lam_t * g_next)
            g_next = out[t, n]
    return out


def test_q_lambda_targets_match_python_loop(cartpole):
    env, params = cartpole
    config = dataclasses.replace(TINY, gamma=0.9, q_lambda=0.7, reward_scaling=0.5)
    qnet, _ = pqn._network(config, env, params)
    T, N = 6, 3
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(T, N, 4)).astype(np.float32)
    final_obs = rng.normal(size=(T, N, 4)).astype(np.float32)
    reward = rng.uniform(-1.0, 2.0, (T, N)).astype(np.float32)
    terminated = np.zeros((T, N), bool)
    truncated = np.zeros((T, N), bool)
    terminated[2, 0] = terminated[5, 1] = True  # incl. a terminal at the segment's end
    truncated[1, 1] = truncated[3, 2] = True
    traj = Trajectory(
        obs=obs,
        action=np.zeros((T, N), np.int32),
        log_prob=np.zeros((T, N), np.float32),
        reward=reward,
        terminated=terminated,
        truncated=truncated,
        final_obs=final_obs,
        episode_return=np.zeros((T, N), np.float32),
    )
    config0 = dataclasses.replace(config, q_lambda=0.0)

    @jax.jit
    def targets(key, tr):
        """The network's Q(final_obs) and the targets at lambda 0.7 and 0: one program."""
        p = qnet.init(key, tr.obs[0, 0])
        q = qnet.apply(p, tr.final_obs)  # [T, N, A]
        return q, [pqn.q_lambda_targets(qnet, p, tr, c) for c in (config, config0)]

    next_q, (got, one_step) = targets(jax.random.key(3), traj)
    next_q = np.asarray(next_q, np.float64)
    expected = _reference_q_lambda(
        0.5 * np.asarray(reward, np.float64), next_q, terminated, truncated, 0.9, 0.7
    )
    np.testing.assert_allclose(np.asarray(got), expected, rtol=1e-5, atol=1e-5)
    # lambda = 0: one-step Q-learning targets r + gamma (1 - term) max_a Q(final_obs)
    td0 = 0.5 * np.asarray(reward) + 0.9 * (1 - terminated) * next_q.max(-1)
    np.testing.assert_allclose(np.asarray(one_step), td0, rtol=1e-5, atol=1e-5)


def test_epsilon_greedy_extremes():
    q = jnp.array([[0.0, 3.0, 1.0]] * 1000)
    key = jax.random.key(0)
    assert np.all(np.asarray(pqn.epsilon_greedy(key, q, 0.0)) == 1)
    uniform = np.asarray(pqn.epsilon_greedy(key, q, 1.0))
    counts = np.bincount(uniform, minlength=3)
    assert counts.min() > 250  # ~333 each


# --------------------------------------------------------------------------- equivalences


@pytest.fixture(scope="module")
def segmented(cartpole):
    """Seed 1 of TINY run segmented (``jit(init)`` then ``jit(update)`` per update): the
    initial carry, the final carry and the stacked metrics. Two compilations, shared by the
    equivalence and the policy tests (a ``pytest -n`` worker that runs only the policy test
    does not compile the batch below)."""
    env, params = cartpole
    trainer = make_train(TINY, env, params)
    carry = jax.jit(trainer.init)(jax.random.split(jax.random.key(0), 2)[1])
    first = carry
    update = jax.jit(trainer.update)
    metrics = []
    for _ in range(trainer.num_updates):
        carry, m = update(carry)
        metrics.append(m)
    metrics = jax.tree.map(lambda *x: np.stack(x), *metrics)
    return first, carry, metrics


@pytest.fixture(scope="module")
def tiny_runs(cartpole, segmented):
    """Two seeds of TINY fused as ``jit(vmap(trainer))``, and seed 1 alone, segmented."""
    env, params = cartpole
    keys = jax.random.split(jax.random.key(0), 2)
    batch_carry, batch_metrics = jax.jit(jax.vmap(make_train(TINY, env, params)))(keys)
    return batch_carry, batch_metrics, *segmented


def test_batch_fused_equals_single_seed_segmented(tiny_runs):
    """Seed 1 of ``jit(vmap(trainer))`` matches the same key run alone, update by update,
    within 1e-5 (vmapped, fused matmuls may reorder float sums; the env steps and the
    epsilon-greedy actions, hence the episode returns, come out identical)."""
    batch_carry, batch_metrics, _, carry, metrics = tiny_runs
    for a, b in zip(
        jax.tree.leaves(batch_carry.params), jax.tree.leaves(carry.params), strict=True
    ):
        np.testing.assert_allclose(np.asarray(a[1]), np.asarray(b), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(batch_metrics["env_steps"][1], metrics["env_steps"])
    np.testing.assert_array_equal(batch_metrics["epsilon"][1], metrics["epsilon"])
    np.testing.assert_allclose(batch_metrics["loss"][1], metrics["loss"], rtol=1e-4, atol=1e-6)
    assert metrics["env_steps"].tolist() == [32, 64, 96]
    # the two seeds really differ
    assert not np.allclose(batch_metrics["loss"][0], batch_metrics["loss"][1])


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"total_timesteps": 100, "num_envs": 4, "rollout_len": 32}, "num_envs \\* rollout_len"),
        ({"num_minibatches": 3}, "num_minibatches"),
        ({"learning_rate": math.nan}, "learning_rate"),
        ({"learning_rate": math.inf}, "learning_rate"),
        ({"max_grad_norm": math.inf}, "max_grad_norm"),
        ({"reward_scaling": 0.0}, "reward_scaling"),
        ({"gamma": 1.5}, "gamma"),
        ({"q_lambda": -0.1}, "q_lambda"),
        ({"end_e": math.nan}, "end_e"),
        ({"exploration_fraction": 0.0}, "exploration_fraction"),
        ({"num_envs": 0}, "num_envs"),
        ({"hidden_sizes": [64]}, "hidden_sizes"),
        ({"optimizer": "sgd"}, "optimizer"),
        ({"activation": "sigmoid"}, "activation"),
        ({"layer_norm": 1}, "layer_norm"),
    ],
)
def test_config_rejects(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PQNConfig(**kwargs)


def test_config_budget_message_names_both_fields():
    with pytest.raises(ValueError) as info:
        PQNConfig(num_envs=8, rollout_len=16, total_timesteps=127)
    assert "total_timesteps" in str(info.value) and "num_envs * rollout_len" in str(info.value)
    config = PQNConfig(num_envs=8, rollout_len=16, num_minibatches=4, total_timesteps=128 * 3 + 5)
    assert (config.batch_size, config.minibatch_size, config.num_updates) == (128, 32, 3)


def test_rejects_continuous_actions():
    env, params = envs.make("Pendulum-v1")
    with pytest.raises(ValueError, match="discrete"):
        make_train(TINY, env, params)
    with pytest.raises(ValueError, match="discrete"):
        make_policy(TINY, env, params)


def test_registry():
    algorithm = get_algorithm("pqn")
    assert algorithm.config_cls is PQNConfig and algorithm.make_train is make_train


# --------------------------------------------------------------------------- policy + learning


def test_policy_greedy_and_epsilon(cartpole, segmented):
    env, params = cartpole
    first, carry, _ = segmented
    act = make_policy(TINY, env, params)
    qnet, _ = pqn._network(TINY, env, params)

    @jax.jit
    def calls(carry, trained, obs, key):
        """Every call checked below, in one program (eagerly each op compiles on its own)."""
        return (
            act(carry, obs),
            act(trained, obs),
            qnet.apply(carry.params, obs),
            act(carry, obs[0]),
            act(carry, obs, key),
        )

    obs = np.random.default_rng(1).normal(size=(32, 4)).astype(np.float32)
    trained = make_train(TINY, env, params).params(carry)  # Trainer.params
    greedy, from_trained, q, one, sampled = calls(carry, trained, obs, jax.random.key(2))
    np.testing.assert_array_equal(greedy, from_trained)
    np.testing.assert_array_equal(greedy, np.argmax(np.asarray(q), axis=-1))
    assert one.shape == () and greedy.dtype == jnp.int32
    assert set(np.asarray(sampled).tolist()) <= {0, 1}
    # training moved the parameters
    before = jax.tree.leaves(first.params)
    assert any(
        not np.allclose(a, b) for a, b in zip(before, jax.tree.leaves(carry.params), strict=True)
    )


@pytest.mark.slow
def test_learns_cartpole(cartpole):
    """40k steps of one seed on a small network: the greedy return is far above a random
    policy's ~22 (keys 0, 1, 2 of this config at 40k steps on CPU: 500, 500, 500; at 30k
    key 0 reached only 282)."""
    env, params = cartpole
    config = PQNConfig(
        num_envs=16,
        rollout_len=32,
        num_minibatches=4,
        update_epochs=4,
        total_timesteps=40_000,
        hidden_sizes=(64, 64),
        learning_rate=3e-3,
        exploration_fraction=0.1,
    )
    trainer = make_train(config, env, params)
    act = make_policy(config, env, params)

    def run(key):
        carry, metrics = trainer(key)
        result = evaluate(lambda o, k: act(carry, o), env, params, jax.random.key(1), 8, 500)
        return metrics, result.returns

    metrics, returns = jax.jit(run)(jax.random.key(0))
    assert int(metrics["env_steps"][-1]) == config.num_updates * config.batch_size
    assert float(jnp.mean(returns)) >= 300.0, returns
    assert np.all(np.isfinite(np.asarray(metrics["loss"])))


def test_cli_train(tmp_path):
    from jaxrl.cli import main

    code = main(
        [
            "train",
            "--algo",
            "pqn",
            "--env",
            "CartPole-v1",
            "--run-dir",
            str(tmp_path / "run"),
            "--no-progress",
            "--no-plots",
            "--no-compile-cache",
            "--fused",
            "--total-timesteps",
            "192",
            "--num-envs",
            "4",
            "--rollout-len",
            "16",
            "--num-minibatches",
            "2",
            "--update-epochs",
            "1",
            "--hidden-sizes",
            "8",
        ]
    )
    assert code == 0
    assert (tmp_path / "run").is_dir()
