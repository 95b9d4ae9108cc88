"""jaxrl.tabular learners: convergence to DP solutions, truncation bootstrapping, batch
invariance, segmentation, sweeps, greedy rollouts."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.tabular import TabularEnv, cliff_walking, make_mdp, sutton_barto_4x4
from jaxrl import dp
from jaxrl.tabular import TabularConfig, greedy_rollout, make_train
from jaxrl.workflow.sweep import config_fn, run_sweep

GAMMA = 0.8
KEYS = jax.random.split(jax.random.key(0), 8)
# The evaluated policy of the prediction tests.
PI = np.array([[0.2, 0.8], [0.5, 0.5], [0.9, 0.1], [0.5, 0.5]])


def small_mdp():
    """3 non-terminal states + 1 terminal, 2 actions, random dynamics, a clear best action."""
    rng = np.random.default_rng(0)
    P = rng.dirichlet(np.ones(4), size=(4, 2))
    R = rng.normal(size=(4, 2, 4)).round(1)
    R[:, 0] += 1.0  # action 0 is better by about 1 everywhere
    return make_mdp(P, R, GAMMA, terminal=[False, False, False, True], init=[1 / 3] * 3 + [0])


@pytest.fixture(scope="module")
def problem():
    mdp = small_mdp()
    env = TabularEnv(mdp, 50)
    q_star = np.asarray(dp.value_iteration(mdp).q)
    v_pi = np.asarray(dp.policy_evaluation_exact(mdp, jnp.asarray(PI, jnp.float32)))
    uniform = dp.uniform_policy(mdp)
    v_unif = np.asarray(dp.policy_evaluation_exact(mdp, uniform))
    q_unif = np.asarray(dp.q_values(mdp, jnp.asarray(v_unif)))
    # Sanity of the fixture: the answers differ by far more than the tolerance below.
    assert np.abs(q_star - q_unif)[:3].max() > 1.0
    return env, q_star, v_pi, q_unif


BASE = TabularConfig(
    num_episodes=1000, epsilon=1.0, alpha_schedule="visit", alpha_c=20.0, episode_chunk=1
)
CASES = {
    # name: (config, target)  where the target is "q_star", "q_unif" (on-policy, epsilon=1),
    # or "v_pi" (prediction of PI)
    "q_learning": (BASE, "q_star"),
    "double_q_learning": (dataclasses.replace(BASE, algorithm="double_q_learning"), "q_star"),
    "model_based": (
        dataclasses.replace(BASE, algorithm="model_based", planning_sweeps=50),
        "q_star",
    ),
    "sarsa": (dataclasses.replace(BASE, algorithm="sarsa"), "q_unif"),
    "expected_sarsa": (dataclasses.replace(BASE, algorithm="expected_sarsa"), "q_unif"),
    "td0": (dataclasses.replace(BASE, algorithm="td0", policy=PI), "v_pi"),
    "mc": (dataclasses.replace(BASE, algorithm="mc", policy=PI, max_episode_steps=60), "v_pi"),
}
TOL = 0.15  # on the mean over 8 seeds (per-seed errors are about 0.05-0.25)


class _Trained(dict):
    """``name -> the 8-seed batch of CASES[name]``, trained on first use: a worker of
    ``pytest -n 2`` trains only the learners of the tests it runs."""

    def __init__(self, env):
        super().__init__()
        self.env = env

    def __missing__(self, name):
        trainer = make_train(CASES[name][0], self.env, self.env.default_params)
        self[name] = jax.jit(jax.vmap(trainer))(KEYS)
        return self[name]


@pytest.fixture(scope="module")
def trained(problem):
    return _Trained(problem[0])


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_converges_to_dp_solution(problem, trained, name):
    _, q_star, v_pi, q_unif = problem
    result = trained[name]
    target = CASES[name][1]
    if target == "v_pi":
        err = np.asarray(result.v).mean(0) - v_pi
    else:
        err = np.asarray(result.q).mean(0) - (q_star if target == "q_star" else q_unif)
    assert np.abs(err[:3]).max() < TOL, err
    assert result.episode_returns.shape == (8, 1000)
    assert np.all(np.asarray(result.episode_lengths) >= 1)
    # Every step taken is counted once: updates of each entry add up to the env steps.
    np.testing.assert_array_equal(
        np.asarray(result.counts).reshape(8, -1).sum(1), np.asarray(result.env_steps[:, -1])
    )


@pytest.mark.parametrize("name", ["sarsa", "double_q_learning", "model_based", "mc"])
def test_seed_in_batch_equals_seed_alone(problem, trained, name):
    env = problem[0]
    cfg = CASES[name][0]
    alone = jax.jit(make_train(cfg, env, env.default_params))(KEYS[5])
    jax.tree.map(lambda b, a: np.testing.assert_array_equal(b[5], a), trained[name], alone)


def test_deterministic_q_learning_is_exact_in_both_modes():
    """alpha = 1 on a deterministic MDP is asynchronous value iteration: Q* exactly."""
    mdp = sutton_barto_4x4()
    env = TabularEnv(mdp, 100)
    q_star = np.asarray(dp.value_iteration(mdp).q)
    episodes = TabularConfig(num_episodes=300, alpha=1.0, epsilon=1.0, episode_chunk=3)
    steps = dataclasses.replace(episodes, num_steps=6000, steps_per_update=500, scan_unroll=2)
    nonterminal = ~np.asarray(mdp.terminal)
    # (scan_unroll=2 once is enough: the visit-count switch is checked on the smaller program)
    no_counts = dataclasses.replace(steps, count_visits=False, scan_unroll=1)
    for cfg in (episodes, steps, no_counts):
        result = jax.jit(make_train(cfg, env, env.default_params))(jax.random.key(1))
        np.testing.assert_array_equal(np.asarray(result.q)[nonterminal], q_star[nonterminal])
        assert (result.counts is None) == (not cfg.count_visits)
    assert result.episode_returns.shape == (12,)  # step mode: one mean per update
    assert int(result.env_steps[-1]) == 6000


def test_truncation_bootstraps():
    """One state, reward 1 per step, no terminal state, time limit 5: V = Q = 1 / (1 - gamma).

    Treating the time limit as termination would give the finite-horizon values (< 4.1).
    """
    mdp = make_mdp(np.ones((1, 1, 1)), np.ones((1, 1, 1)), 0.8)
    env = TabularEnv(mdp, max_steps_in_episode=5)
    for algorithm in ("td0", "q_learning", "mc"):
        cfg = TabularConfig(algorithm=algorithm, num_episodes=300, alpha=0.1, episode_chunk=1)
        result = jax.jit(make_train(cfg, env, env.default_params))(jax.random.key(0))
        assert float(result.v[0]) == pytest.approx(5.0, abs=0.05), algorithm
        np.testing.assert_array_equal(result.episode_lengths, 5)
    # max_episode_steps truncates too (before the env's own limit).
    cfg = TabularConfig(algorithm="td0", num_episodes=300, alpha=0.1, max_episode_steps=3)
    result = jax.jit(make_train(cfg, env, env.default_params))(jax.random.key(0))
    assert float(result.v[0]) == pytest.approx(5.0, abs=0.05)
    np.testing.assert_array_equal(result.episode_lengths, 3)


def test_segmented_equals_fused_and_chunking_is_invisible(problem):
    env = problem[0]
    cfg = TabularConfig(
        algorithm="expected_sarsa",
        num_episodes=2,
        temperature=0.5,
        q_init="random",
        q_init_scale=0.5,
        alpha_schedule="visit",
        episode_chunk=1,
    )
    trainer = make_train(cfg, env, env.default_params)
    key = jax.random.key(7)
    fused = jax.jit(trainer)(key)
    # Eager (no jit) update by update, as a Python loop (each eager update compiles its own
    # episode loop: two updates, not more).
    carry = trainer.init(key)
    metrics = []
    for _ in range(cfg.num_episodes):
        carry, m = trainer.update(carry)
        metrics.append(m)
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *metrics)
    segmented = trainer.finalize(carry, stacked)
    jax.tree.map(np.testing.assert_array_equal, fused, segmented)
    # The episode loop's chunk size changes speed, never results.
    chunked = jax.jit(
        make_train(dataclasses.replace(cfg, episode_chunk=4), env, env.default_params)
    )
    jax.tree.map(np.testing.assert_array_equal, fused, chunked(key))


def test_sweep_equals_individual_runs(problem):
    env = problem[0]
    base = TabularConfig(algorithm="sarsa", num_episodes=20, episode_chunk=1)
    fn = config_fn(lambda cfg: make_train(cfg, env, env.default_params), base)
    grid = {"alpha": [0.1, 0.5], "epsilon": [0.05, 0.3]}
    res = run_sweep(fn, grid, num_seeds=3, base_seed=11)
    assert res.axes == ("alpha", "epsilon", "seed")
    assert res.values.q.shape == (2, 2, 3, 4, 2)
    # Each run alone: alpha (numeric) is an argument, so one compilation serves both values.
    alone = jax.jit(
        lambda alpha, key: make_train(
            dataclasses.replace(base, alpha=alpha, epsilon=0.3), env, env.default_params
        )(key)
    )
    for i, alpha in enumerate(grid["alpha"]):
        for k in range(3):
            out = alone(alpha, jax.random.fold_in(jax.random.key(11), k))
            swept = jax.tree.map(lambda x, i=i, k=k: x[i, 1, k], res.values)
            jax.tree.map(np.testing.assert_array_equal, swept, out)


def test_initialisation_options(problem):
    env = problem[0]
    for cfg, check in [
        (TabularConfig(q_init="constant", q_init_value=5.0), lambda q: np.all(q == 5.0)),
        (TabularConfig(q_init="random", q_init_scale=0.01), lambda q: np.abs(q).max() <= 0.01),
        (TabularConfig(), lambda q: np.all(q == 0.0)),
    ]:
        q = np.asarray(make_train(cfg, env, env.default_params).init(jax.random.key(0)).tables.q)
        assert q.shape == (4, 2) and check(q)
    q = make_train(TabularConfig(q_init="random"), env, None).init(jax.random.key(0)).tables.q
    assert len(np.unique(np.asarray(q))) == 8


def test_greedy_rollout_of_q_star_walks_the_cliff_edge():
    mdp = cliff_walking()
    env = TabularEnv(mdp, 100)
    q_star = dp.value_iteration(mdp).q
    roll = jax.jit(greedy_rollout, static_argnums=(0, 4))(
        env, env.default_params, q_star, jax.random.key(0), 50
    )
    assert bool(roll.terminated) and int(roll.length) == 13
    assert float(roll.episode_return) == -13.0
    # Up from the start (36), along row 2 (24..35), down into the goal (47).
    np.testing.assert_array_equal(roll.states[:14], [36, *range(24, 36), 47])
