"""jaxrl.tabular building blocks: update rules against hand-computed steps, policies, config."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.tabular import TabularEnv, random_walk
from jaxrl.returns import discounted_sum
from jaxrl.tabular import (
    TabularConfig,
    boltzmann_probs,
    double_q_learning_update,
    epsilon_greedy_probs,
    expected_sarsa_update,
    first_visits,
    make_train,
    mc_update,
    q_learning_update,
    sample_action,
    sarsa_update,
    td0_update,
)
from jaxrl.tabular.model_based import backup_pair, init_model, plan, update_model

Q = jnp.array([[1.0, 2.0, 0.0], [0.5, -1.0, 3.0], [4.0, 4.0, 1.0]])  # [S=3, A=3]


def both(fn):
    """Run ``fn`` eagerly and jitted; check they agree and return the eager result."""
    eager = fn()
    jitted = jax.jit(fn)()
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6), eager, jitted)
    return eager


def test_td0_update_by_hand():
    v = jnp.array([0.0, 0.5, 2.0])
    # v[1] += 0.1 * (1 + 0.9 * v[2] - v[1]) = 0.5 + 0.1 * (1 + 1.8 - 0.5) = 0.73
    out = both(lambda: td0_update(v, 1, 1.0, 0.9, 2, 0.1))
    np.testing.assert_allclose(out, [0.0, 0.73, 2.0], rtol=1e-6)
    # Terminal transition: discount 0 ignores v[s_t].
    out = td0_update(v, 1, 1.0, 0.0, 2, 0.5)
    np.testing.assert_allclose(out, [0.0, 0.75, 2.0], rtol=1e-6)


def test_sarsa_update_by_hand():
    # q[0, 1] += 0.5 * (-1 + 0.9 * q[1, 2] - q[0, 1]) = 2 + 0.5 * (-1 + 2.7 - 2) = 1.85
    out = both(lambda: sarsa_update(Q, 0, 1, -1.0, 0.9, 1, 2, 0.5))
    expected = np.asarray(Q).copy()
    expected[0, 1] = 1.85
    np.testing.assert_allclose(out, expected, rtol=1e-6)


def test_q_learning_update_by_hand():
    # max_a q[2] = 4: q[1, 0] += 0.1 * (0 + 1.0 * 4 - 0.5) = 0.85
    out = both(lambda: q_learning_update(Q, 1, 0, 0.0, 1.0, 2, 0.1))
    assert float(out[1, 0]) == pytest.approx(0.85)
    assert float(jnp.sum(jnp.abs(out - Q))) == pytest.approx(0.35)
    # With legal actions {2} at s_t only: max = 1 -> q[1, 0] += 0.1 * (1 - 0.5) = 0.55.
    legal = jnp.array([False, False, True])
    out = q_learning_update(Q, 1, 0, 0.0, 1.0, 2, 0.1, legal)
    assert float(out[1, 0]) == pytest.approx(0.55)


def test_expected_sarsa_update_by_hand():
    probs = epsilon_greedy_probs(Q[1], 0.3)  # greedy a=2: [0.1, 0.1, 0.8]
    np.testing.assert_allclose(probs, [0.1, 0.1, 0.8], rtol=1e-6)
    # E q[1] = 0.05 - 0.1 + 2.4 = 2.35; q[0, 0] += 0.5 * (1 + 0.5 * 2.35 - 1) = 1.5875
    out = both(lambda: expected_sarsa_update(Q, 0, 0, 1.0, 0.5, 1, probs, 0.5))
    assert float(out[0, 0]) == pytest.approx(1.5875)


def test_double_q_learning_update_by_hand():
    q2 = jnp.array([[0.0, 0.0, 0.0], [10.0, 20.0, 30.0], [-1.0, -2.0, -3.0]])
    # Update Q1: argmax Q1[1] = 2, evaluated by Q2[1, 2] = 30:
    # Q1[0, 0] += 0.1 * (1 + 1 * 30 - 1) = 4.
    q1n, q2n = both(lambda: double_q_learning_update(Q, q2, 0, 0, 1.0, 1.0, 1, 0.1, True))
    assert float(q1n[0, 0]) == pytest.approx(4.0)
    np.testing.assert_array_equal(q2n, q2)
    # Update Q2: argmax Q2[1] = 2 evaluated by Q1[1, 2] = 3: Q2[0, 0] += 0.1 * (1 + 3 - 0) = 0.4.
    q1n, q2n = double_q_learning_update(Q, q2, 0, 0, 1.0, 1.0, 1, 0.1, False)
    np.testing.assert_array_equal(q1n, Q)
    assert float(q2n[0, 0]) == pytest.approx(0.4)
    # Selector ties go to the lowest index: argmax Q1[2] = 0 (4 = 4), Q2[2, 0] = -1.
    q1n, _ = double_q_learning_update(Q, q2, 0, 0, 0.0, 1.0, 2, 1.0, True)
    assert float(q1n[0, 0]) == pytest.approx(-1.0)


def test_update_rules_vmap_over_transitions():
    s = jnp.array([0, 1, 2])
    a = jnp.array([1, 0, 2])
    out = jax.vmap(lambda s, a: q_learning_update(Q, s, a, 1.0, 0.5, 2, 0.5))(s, a)
    for i in range(3):
        np.testing.assert_allclose(out[i], q_learning_update(Q, s[i], a[i], 1.0, 0.5, 2, 0.5))


def test_mc_returns_and_updates_by_hand():
    # Episode s: 1, 2, 1 with rewards 0, 0, 1 then terminal; padding of 2 steps.
    states = jnp.array([1, 2, 1, 0, 0])
    rewards = jnp.array([0.0, 0.0, 1.0, 0.0, 0.0])
    discounts = jnp.array([0.9, 0.9, 0.0, 1.0, 1.0])
    g = both(lambda: discounted_sum(rewards, discounts, jnp.float32(5.0)))
    np.testing.assert_allclose(g[:3], [0.81, 0.9, 1.0], rtol=1e-6)
    mask = jnp.arange(5) < 3
    np.testing.assert_array_equal(first_visits(states, mask, 3), [True, True, False, False, False])
    v = jnp.zeros(3)
    n = jnp.zeros(3, jnp.int32)
    # Every-visit, alpha 0.5, in time order: v1 = 0.405, v2 = 0.45, then v1 += 0.5 (1 - 0.405).
    v1, n1 = mc_update(v, n, states, g, mask, lambda n: 0.5)
    np.testing.assert_allclose(v1, [0.0, 0.405 + 0.5 * (1 - 0.405), 0.45], rtol=1e-6)
    np.testing.assert_array_equal(n1, [0, 2, 1])
    # Sample averages (alpha = 1 / (1 + n)): v1 = mean(0.81, 1.0).
    v2, _ = mc_update(v, n, states, g, mask, lambda n: 1.0 / (1.0 + n))
    np.testing.assert_allclose(v2, [0.0, 0.905, 0.9], rtol=1e-6)
    v3, n3 = mc_update(v, n, states, g, first_visits(states, mask, 3), lambda n: 1.0 / (1.0 + n))
    np.testing.assert_allclose(v3, [0.0, 0.81, 0.9], rtol=1e-6)
    np.testing.assert_array_equal(n3, [0, 1, 1])


def test_policies():
    q = jnp.array([1.0, 3.0, 3.0, 0.0])
    # Ties share the greedy mass: 0.2 / 4 + 0.8 / 2 at the two maxima.
    np.testing.assert_allclose(epsilon_greedy_probs(q, 0.2), [0.05, 0.45, 0.45, 0.05], rtol=1e-6)
    legal = jnp.array([True, False, True, True])
    np.testing.assert_allclose(epsilon_greedy_probs(q, 0.3, legal), [0.1, 0.0, 0.8, 0.1], rtol=1e-6)
    b = boltzmann_probs(q, 2.0)
    # float32 softmax: within 1e-6 relative on every backend (the GPU's exp differs from
    # NumPy's in the last bits: 1.05e-7 relative seen on an H100).
    expected = np.exp(np.asarray(q) / 2) / np.exp(np.asarray(q) / 2).sum()
    np.testing.assert_allclose(b, expected, rtol=1e-6)
    assert float(boltzmann_probs(q, 1.0, legal)[1]) == 0.0
    # Inverse CDF: u in [0.05, 0.5) -> 1, [0.5, 0.95) -> 2.
    probs = epsilon_greedy_probs(q, 0.2)
    draws = [int(sample_action(probs, jnp.float32(u))) for u in (0.0, 0.04, 0.06, 0.49, 0.51, 0.96)]
    assert draws == [0, 0, 1, 1, 2, 3]
    # Frequencies over many uniforms match the probabilities; zero-probability never drawn.
    u = jax.random.uniform(jax.random.key(0), (20000,))
    a = jax.vmap(sample_action, (None, 0))(epsilon_greedy_probs(q, 0.3, legal), u)
    freq = np.bincount(np.asarray(a), minlength=4) / 20000
    np.testing.assert_allclose(freq, [0.1, 0.0, 0.8, 0.1], atol=0.015)


def test_model_based_planning_by_hand():
    # 2 states x 1 action chain 0 -> 1 (terminal), reward -1; and a self-loop seen at state 0.
    m = init_model(2, 2)
    m = update_model(m, 0, 0, -1.0, jnp.bool_(True), 1)
    m = update_model(m, 0, 0, -3.0, jnp.bool_(False), 0)  # P(0|0,0) = P(1|0,0) = 1/2, r = -2
    m = update_model(m, 0, 1, 5.0, jnp.bool_(False), 0, active=False)  # ignored
    assert float(m.counts.sum()) == 2.0 and bool(m.terminal[1]) and not bool(m.terminal[0])
    q = jnp.zeros((2, 2))
    # q(0, 0) = -2 + 0.5 (0.5 max q(0) + 0.5 * 0) on visited pairs; q(0, 1) stays 0 (unvisited),
    # so max q(0) = 0 and the fixed point is -2.
    np.testing.assert_allclose(plan(m, q, jnp.float32(0.5), 10), [[-2.0, 0.0], [0.0, 0.0]])
    # Only action 0 legal: v(0) = q(0, 0) -> q = -2 + 0.25 q  ->  -8/3.
    legal = jnp.array([[True, False], [True, True]])
    np.testing.assert_allclose(plan(m, q, 0.5, 60, legal)[0, 0], -8 / 3, rtol=1e-5)
    q1 = backup_pair(m, q, 0, 0, 0.5)
    assert float(q1[0, 0]) == pytest.approx(-2.0)


def _env():
    return TabularEnv(random_walk(), 100)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha=-0.1), "alpha must be in"),
        (dict(epsilon=1.5), "epsilon must be in"),
        (dict(epsilon=-0.01), "epsilon must be in"),
        (dict(num_episodes=0), "num_episodes must be a positive int"),
        (dict(algorithm="qlearning"), "algorithm must be one of"),
        (dict(temperature=0.0), "temperature must be in"),
        (dict(gamma=1.5), "gamma must be in"),
        (dict(alpha_schedule="harmonic"), "alpha_schedule must be one of"),
        (dict(q_init="ones"), "q_init must be one of"),
        (dict(max_episode_steps=0), "max_episode_steps must be a positive int"),
        (dict(algorithm="td0", policy=[[0.5, 0.4]]), "rows must sum to 1"),
        (dict(algorithm="sarsa", policy=[[1.0]]), "learns its own"),
        (dict(num_steps=1000, steps_per_update=300), "divisible"),
        (dict(algorithm="mc", num_steps=1000), "needs episodes"),
        (dict(action_mask=np.array([[True], [False]])), "state 1 has no legal action"),
    ],
)
def test_bad_configs_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TabularConfig(**kwargs)


def test_bad_shapes_raise_at_make_train():
    env = _env()  # S = 7, A = 1
    with pytest.raises(ValueError, match=r"TD policy must have shape \[S, A\]=\(7, 1\)"):
        make_train(TabularConfig(algorithm="td0", policy=np.ones((5, 1))), env, env.default_params)
    with pytest.raises(ValueError, match="action_mask must have shape"):
        cfg = TabularConfig(action_mask=np.ones((3, 1), bool))
        make_train(cfg, env, env.default_params)
    with pytest.raises(ValueError, match="Discrete observation"):
        from envs.spaces import Box

        class BoxEnv(TabularEnv):
            def observation_space(self, params=None):
                return Box(0.0, 1.0, (2,))

        make_train(TabularConfig(), BoxEnv(random_walk()), None)


def test_config_is_frozen_and_sweepable():
    cfg = TabularConfig(algorithm="td0", policy=np.ones((7, 1)))
    with pytest.raises(AttributeError):
        cfg.alpha = 0.3
    # Numeric fields accept tracers (checks skip them).
    out = jax.jit(lambda a: TabularConfig(alpha=a).alpha * 2)(0.25)
    assert float(out) == 0.5


def test_make_policy_greedy_behaviour_and_prediction():
    import envs
    from jaxrl.tabular import Tables, make_policy

    env, params = envs.make("FrozenLake-v1")
    q = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    states = jnp.arange(16)
    greedy = make_policy(TabularConfig(epsilon=0.0), env, params)
    # double Q-learning acts on (Q1 + Q2) / 2
    double = make_policy(TabularConfig(algorithm="double_q_learning"), env, params)
    tables = Tables(q=q, q2=-3.0 * q, v=None, n=None, model=None)
    # epsilon = 1: uniform over the four actions
    uniform = make_policy(TabularConfig(epsilon=1.0), env, params)
    # prediction learners follow the evaluated policy
    pi = np.arange(16) % 4
    td0 = make_policy(TabularConfig(algorithm="td0", policy=pi), env, params)

    @jax.jit
    def calls(q, tables, key1, key2, key3):
        """Every call checked below, in one program (eagerly each op compiles on its own)."""
        return (
            greedy(q, states),
            greedy(q, states, key1),
            greedy(q, 5),
            double(tables, states),
            uniform(q, jnp.zeros(4000, jnp.int32), key2),
            td0(None, states),
            td0(None, states, key3),
        )

    keys = (jax.random.key(1), jax.random.key(2), jax.random.key(3))
    g, g_key, g5, d, draws, t, t_key = calls(q, tables, *keys)
    np.testing.assert_array_equal(g, np.argmax(q, -1))
    np.testing.assert_array_equal(g_key, np.argmax(q, -1))
    assert int(g5) == int(np.argmax(q[5]))
    np.testing.assert_array_equal(d, np.argmin(q, -1))
    np.testing.assert_allclose(np.bincount(np.asarray(draws), minlength=4) / 4000, 0.25, atol=0.03)
    np.testing.assert_array_equal(t, pi)
    np.testing.assert_array_equal(t_key, pi)
