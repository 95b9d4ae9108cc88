"""Dynamic programming (jaxrl.dp): textbook values, solver agreement, dense vs sparse, batching."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import tabular as T
from jaxrl import dp


def x64():
    """64-bit context (``jax.enable_x64``: public since jax 0.8, on 0.10 and 0.11)."""
    return jax.enable_x64(True)


def in_x64(test):
    """Run a test in float64 (tests without it run in the default float32)."""

    @functools.wraps(test)
    def wrapped(*args, **kwargs):
        with x64():
            return test(*args, **kwargs)

    return wrapped


S, A, B = 8, 3, 3  # the Garnet shape every agreement test shares (one compile per solver)


def garnet(seed=0, gamma=0.9):
    return T.garnet(jax.random.key(seed), S, A, 3, gamma)


def np_backup(mdp, v):
    P, R = np.asarray(mdp.P), np.asarray(mdp.R)
    v = np.where(np.asarray(mdp.terminal), 0.0, v)
    return np.einsum("sat,sat->sa", P, R + float(mdp.gamma) * v[None, None, :])


def two_equal_policies(gamma=0.9):
    """Action 1 duplicates action 0: every policy is optimal (PI must still stop)."""
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = P[1, :, 2] = 1.0
    P[2, :, 2] = 1.0
    R = np.zeros((3, 2, 3))
    R[0, :, 1], R[1, :, 2] = 1.0, 2.0
    return T.make_mdp(P, R, gamma, terminal=np.array([False, False, True]))


# --- textbook values (float32: what users get by default) --------------------------------------


def test_sutton_barto_4x4_random_policy_and_gamma1_solvers():
    mdp = T.sutton_barto_4x4()  # gamma = 1, episodic
    want = np.array([0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20, -14, 0])
    pi = dp.uniform_policy(mdp)
    res = dp.policy_evaluation(mdp, pi, tol=1e-4)
    assert bool(res.converged)
    np.testing.assert_allclose(res.values, want, atol=2e-3)
    np.testing.assert_allclose(dp.policy_evaluation_exact(mdp, pi), want, atol=2e-4)
    steps = np.array([0, 1, 2, 3, 1, 2, 3, 2, 2, 3, 2, 1, 3, 2, 1, 0])  # to the nearest corner
    for solve in (dp.value_iteration, dp.policy_iteration, dp.modified_policy_iteration):
        opt = solve(mdp)
        assert bool(opt.converged) and int(opt.iterations) <= 5, solve.__name__
        np.testing.assert_array_equal(opt.values, -steps)
        assert np.isinf(float(opt.error_bound)) == (float(opt.delta) > 0)  # no bound at gamma 1


def test_sutton_barto_5x5_random_and_optimal():
    mdp = T.sutton_barto_5x5()
    v_rand = dp.policy_evaluation_exact(mdp, dp.uniform_policy(mdp))
    np.testing.assert_allclose(v_rand[:5], [3.3, 8.8, 4.4, 5.3, 1.5], atol=0.05)
    res = dp.value_iteration(mdp)
    assert bool(res.converged)
    np.testing.assert_allclose(res.values[:5], [22.0, 24.4, 22.0, 19.4, 17.5], atol=0.05)
    assert int(res.policy[1]) == int(res.policy[3]) == 0  # from A and B every action teleports


def test_russell_norvig_4x3_optimal():
    mdp = T.russell_norvig_4x3()  # gamma = 1, episodic
    want = [0.812, 0.868, 0.918, 0, 0.762, 0.660, 0, 0.705, 0.655, 0.611, 0.388]
    arrows = [1, 1, 1, 0, 0, 0, 0, 0, 3, 3, 3]  # -> -> -> (+1) / ^ ^ (-1) / ^ < < <
    for solve in (dp.value_iteration, dp.policy_iteration, dp.modified_policy_iteration):
        res = solve(mdp)
        assert bool(res.converged), solve.__name__
        np.testing.assert_allclose(res.values, want, atol=1e-3, err_msg=solve.__name__)
        nonterminal = ~np.asarray(mdp.terminal)
        np.testing.assert_array_equal(
            np.asarray(res.policy)[nonterminal], np.array(arrows)[nonterminal]
        )


# --- building blocks --------------------------------------------------------------------------


@in_x64
def test_q_values_by_hand_and_terminal_masking():
    mdp = two_equal_policies(gamma=0.5)
    v = jnp.array([10.0, 4.0, 99.0])  # the terminal's 99 must be read as 0
    q = dp.q_values(mdp, v)
    np.testing.assert_allclose(q, [[1 + 0.5 * 4] * 2, [2.0] * 2, [0.0] * 2])
    g = garnet()
    v = jnp.linspace(-1, 1, S)
    np.testing.assert_allclose(dp.q_values(g, v), np_backup(g, np.asarray(v)), atol=1e-12)
    np.testing.assert_allclose(
        dp.q_values(T.to_sparse(g), v), np_backup(g, np.asarray(v)), atol=1e-12
    )


def test_greedy_policy_ties_lowest_index():
    q = jnp.array([[1.0, 1.0 + 1e-7, 0.0], [0.0, 2.0, 2.0], [3.0, 1.0, 5.0]], jnp.float32)
    np.testing.assert_array_equal(dp.greedy_policy(q), [0, 1, 2])  # 1e-7 is a float32 tie
    np.testing.assert_array_equal(dp.greedy_policy(q, tol=0.0), [1, 1, 2])
    np.testing.assert_array_equal(dp.greedy_policy(q, tol=3.0), [0, 0, 0])


# --- evaluation -------------------------------------------------------------------------------


@in_x64
def test_policy_evaluation_iterative_equals_exact():
    g = garnet()
    rng = np.random.default_rng(0)
    stochastic = jnp.asarray(rng.dirichlet(np.ones(A), S))
    deterministic = jnp.asarray(rng.integers(0, A, S), jnp.int32)
    for pi in (stochastic, deterministic):
        it = dp.policy_evaluation(g, pi)
        assert bool(it.converged) and float(it.delta) < 1e-8
        exact = dp.policy_evaluation_exact(g, pi)
        np.testing.assert_allclose(it.values, exact, atol=1e-7)
        # v_pi = r_pi + gamma P_pi v_pi, checked with NumPy
        P = np.einsum("sa,sat->st", np.asarray(jax.nn.one_hot(pi, A) if pi.ndim == 1 else pi), g.P)
        probs = np.asarray(jax.nn.one_hot(pi, A) if pi.ndim == 1 else pi)
        r = np.sum(probs * np.asarray(g.expected_reward()), -1)
        np.testing.assert_allclose(np.linalg.solve(np.eye(S) - 0.9 * P, r), exact, atol=1e-10)


@in_x64
def test_policy_evaluation_gamma1_episodic_and_improper():
    mdp = two_equal_policies(gamma=1.0)
    np.testing.assert_allclose(dp.policy_evaluation_exact(mdp, jnp.zeros(3, jnp.int32)), [3, 2, 0])
    np.testing.assert_allclose(dp.policy_evaluation(mdp, dp.uniform_policy(mdp)).values, [3, 2, 0])
    # A self-loop with reward -1 at gamma = 1 never terminates: honest non-convergence.
    P = np.eye(2)[:, None, :]  # state 0 loops forever; state 1 (terminal) is unreachable
    loop = T.make_mdp(P, -np.ones((2, 1)), 1.0, terminal=np.array([False, True]))
    res = dp.policy_evaluation(loop, jnp.zeros(2, jnp.int32), max_iters=50)
    assert not bool(res.converged) and int(res.iterations) == 50


@in_x64
def test_markov_chain_values_methods_agree():
    rng = np.random.default_rng(1)
    P = rng.dirichlet(np.ones(6), 6)
    r = rng.normal(size=6)
    solve = dp.markov_chain_values(P, r, 0.8)
    np.testing.assert_allclose(solve, np.linalg.solve(np.eye(6) - 0.8 * P, r), atol=1e-12)
    np.testing.assert_allclose(
        dp.markov_chain_values(P, r, 0.8, method="iterate"), solve, atol=1e-7
    )
    walk = T.random_walk()  # gamma 1, terminal ends: v(i) = i / 6
    P_walk, r_walk = np.asarray(walk.P[:, 0]), np.asarray(walk.expected_reward()[:, 0])
    for method in ("solve", "iterate"):
        v = dp.markov_chain_values(P_walk, r_walk, 1.0, method, terminal=walk.terminal)
        np.testing.assert_allclose(v[1:-1], np.arange(1, 6) / 6, atol=1e-7)


# --- control ----------------------------------------------------------------------------------


@in_x64
def test_vi_pi_mpi_agree_on_garnet():
    g = garnet(gamma=0.95)
    vi = dp.value_iteration(g)
    pi = dp.policy_iteration(g)
    mpi = dp.modified_policy_iteration(g)  # m = 16: the program the other Garnet tests use
    v_star = dp.policy_evaluation_exact(g, pi.policy)
    for res in (vi, pi, mpi):
        assert bool(res.converged)
        np.testing.assert_allclose(res.values, v_star, atol=1e-6)
        np.testing.assert_array_equal(res.policy, pi.policy)
        np.testing.assert_allclose(res.values, res.q.max(-1))
        np.testing.assert_array_equal(res.policy, dp.greedy_policy(res.q))
    # Bellman optimality with NumPy, and MPI needs far fewer optimality backups than VI.
    np.testing.assert_allclose(np_backup(g, np.asarray(v_star)).max(-1), v_star, atol=1e-10)
    assert int(pi.iterations) < int(mpi.iterations) < int(vi.iterations)
    unrolled = dp.value_iteration(g, unroll=4)  # 4 backups per loop check: same result
    assert int(unrolled.iterations) == int(vi.iterations)
    np.testing.assert_array_equal(unrolled.values, vi.values)


@in_x64
def test_solvers_agree_on_5x5_with_ties():
    """Several actions are optimal in some cells: compare the values of the policies."""
    mdp = T.sutton_barto_5x5()
    results = [dp.value_iteration(mdp), dp.policy_iteration(mdp), dp.modified_policy_iteration(mdp)]
    for res in results:
        np.testing.assert_allclose(res.values, results[0].values, atol=1e-7)
        np.testing.assert_allclose(
            dp.policy_evaluation_exact(mdp, res.policy), results[1].values, atol=1e-7
        )


@in_x64
def test_policy_iteration_terminates_with_equal_policies():
    for gamma in (0.9, 1.0):
        mdp = two_equal_policies(gamma)
        res = dp.policy_iteration(mdp)
        assert bool(res.converged) and int(res.iterations) <= 2
        np.testing.assert_allclose(res.values, [1 + gamma * 2, 2, 0])
        np.testing.assert_array_equal(res.policy, [0, 0, 0])  # lowest index among ties


@in_x64
def test_span_stop_gives_epsilon_optimal_policy():
    g = garnet(seed=3, gamma=0.95)
    v_star = dp.policy_iteration(g).values
    eps = 1e-2
    span = dp.value_iteration(g, tol=eps, stop="span")
    norm = dp.value_iteration(g, tol=eps)
    assert bool(span.converged) and float(span.error_bound) < eps
    assert int(span.iterations) < int(norm.iterations)
    gap = np.asarray(v_star - dp.policy_evaluation_exact(g, span.policy))
    assert gap.min() >= -1e-10 and gap.max() <= float(span.error_bound)
    mpi = dp.modified_policy_iteration(g, m=4, tol=eps, stop="span")
    gap = np.asarray(v_star - dp.policy_evaluation_exact(g, mpi.policy))
    assert bool(mpi.converged) and gap.max() <= float(mpi.error_bound) < eps
    fixed = dp.value_iteration(g, stop="none", max_iters=7)
    assert int(fixed.iterations) == 7


def test_float32_tiny_tol_stops_at_precision_floor():
    g = T.garnet(jax.random.key(0), S, A, 3, 0.99)
    res = dp.value_iteration(g, tol=1e-8)  # 1e-8 is below the ulp of values ~50
    assert bool(res.converged) and int(res.iterations) < 5_000
    with x64():
        g64 = T.garnet(jax.random.key(0), S, A, 3, 0.99)
        ref = dp.policy_iteration(g64).values
    np.testing.assert_allclose(res.values, ref, rtol=2e-5)
    ev = dp.policy_evaluation(g, res.policy, tol=1e-12)
    assert bool(ev.converged) and int(ev.iterations) < 5_000


@in_x64
def test_finite_horizon_matches_python_loop():
    g = garnet(gamma=1.0)
    H = 6
    res = dp.finite_horizon_values(g, H)
    assert res.values.shape == (H + 1, S) and res.policies.shape == (H, S)
    v = np.zeros(S)
    for k in range(1, H + 1):
        q = np_backup(g, v)
        np.testing.assert_array_equal(res.policies[k - 1], q.argmax(-1))
        v = q.max(-1)
        np.testing.assert_allclose(res.values[k], v, atol=1e-12)
    np.testing.assert_array_equal(res.values[0], 0.0)
    sparse = dp.finite_horizon_values(T.to_sparse(g), H)
    np.testing.assert_allclose(sparse.values, res.values, atol=1e-12)
    assert dp.finite_horizon_values(g, 0).values.shape == (1, S)


# --- dense vs sparse, jit vs no-jit, batches -------------------------------------------------


@in_x64
def test_dense_and_sparse_agree():
    key = jax.random.key(5)
    dense = T.garnet(key, S, A, 3, 0.9)
    sparse = T.garnet_sparse(key, S, A, 3, 0.9)
    pi = jnp.arange(S, dtype=jnp.int32) % A
    np.testing.assert_allclose(
        dp.policy_evaluation(sparse, pi).values, dp.policy_evaluation(dense, pi).values, atol=1e-9
    )
    np.testing.assert_allclose(
        dp.policy_evaluation_exact(sparse, dp.uniform_policy(sparse)),
        dp.policy_evaluation_exact(dense, dp.uniform_policy(dense)),
        atol=1e-10,
    )
    for solve in (dp.value_iteration, dp.policy_iteration, dp.modified_policy_iteration):
        d, s = solve(dense), solve(sparse)
        np.testing.assert_allclose(s.values, d.values, atol=1e-8, err_msg=solve.__name__)
        np.testing.assert_array_equal(s.policy, d.policy)


@in_x64
def test_jit_and_no_jit_agree():
    mdp = two_equal_policies(0.9)
    with jax.disable_jit():  # lax.while_loop runs as a Python loop, op by op
        eager = dp.value_iteration(mdp)
    jitted = jax.jit(dp.value_iteration)(mdp)
    assert int(eager.iterations) == int(jitted.iterations) == 3
    np.testing.assert_allclose(eager.values, jitted.values, atol=1e-14)
    np.testing.assert_array_equal(eager.policy, jitted.policy)


@in_x64
def test_vmapped_batch_equals_one_by_one():
    keys = jax.random.split(jax.random.key(7), B)
    batch = jax.vmap(lambda k: T.garnet(k, S, A, 3, 0.9))(keys)
    singles = [T.garnet(k, S, A, 3, 0.9) for k in keys]
    for solve in (dp.value_iteration, dp.policy_iteration, dp.modified_policy_iteration):
        out = jax.jit(jax.vmap(solve))(batch)
        for i, m in enumerate(singles):
            one = solve(m)
            np.testing.assert_allclose(out.values[i], one.values, atol=1e-12)
            np.testing.assert_array_equal(out.policy[i], one.policy)
            assert int(out.iterations[i]) == int(one.iterations), solve.__name__
        if solve is dp.value_iteration:
            sparse = jax.vmap(solve)(T.to_sparse(batch))
            np.testing.assert_allclose(sparse.values, out.values, atol=1e-9)
    # over gammas
    gammas = jnp.array([0.5, 0.9, 0.99])
    by_gamma = jax.vmap(lambda gm: dp.value_iteration(singles[0].replace(gamma=gm)))(gammas)
    for gm, v in zip(gammas, by_gamma.values, strict=True):
        np.testing.assert_allclose(
            v, dp.value_iteration(singles[0].replace(gamma=gm)).values, atol=1e-12
        )
    # over policies
    pis = jnp.asarray(np.random.default_rng(0).integers(0, A, (B, S)), jnp.int32)
    evs = jax.vmap(dp.policy_evaluation_exact, in_axes=(None, 0))(singles[0], pis)
    for pi, v in zip(pis, evs, strict=True):
        np.testing.assert_allclose(v, dp.policy_evaluation_exact(singles[0], pi), atol=1e-12)


# --- bad inputs -------------------------------------------------------------------------------


@in_x64
def test_bad_inputs_raise_value_errors():
    g = garnet()
    uniform = dp.uniform_policy(g)
    with pytest.raises(ValueError, match=r"shape \[S\]"):
        dp.policy_evaluation(g, jnp.zeros(S + 1, jnp.int32))
    with pytest.raises(ValueError, match=r"shape \[S, A\]"):
        dp.policy_evaluation_exact(g, jnp.ones((S, A + 1)) / (A + 1))
    with pytest.raises(ValueError, match="integer actions need an int dtype"):
        dp.policy_evaluation(g, jnp.zeros(S))
    with pytest.raises(ValueError, match="rows must sum to 1"):
        dp.policy_evaluation(g, uniform * 2)
    with pytest.raises(ValueError, match=r"actions must be in \[0, 3\)"):
        dp.policy_evaluation(g, jnp.full(S, A, jnp.int32))
    with pytest.raises(ValueError, match="tol must be"):
        dp.value_iteration(g, tol=-1.0)
    with pytest.raises(ValueError, match="tol must be"):
        dp.policy_evaluation(g, uniform, tol=float("nan"))
    with pytest.raises(ValueError, match="max_iters"):
        dp.policy_iteration(g, max_iters=0)
    with pytest.raises(ValueError, match="horizon"):
        dp.finite_horizon_values(g, -1)
    with pytest.raises(ValueError, match="stop"):
        dp.value_iteration(g, stop="span-ish")
    with pytest.raises(ValueError, match="gamma < 1"):
        dp.value_iteration(T.sutton_barto_4x4(), stop="span")
    with pytest.raises(ValueError, match="m must be"):
        dp.modified_policy_iteration(g, m=0)
    with pytest.raises(ValueError, match="batch of MDPs"):
        dp.value_iteration(T.stack([g, g]))
    with pytest.raises(ValueError, match="v0 must have shape"):
        dp.value_iteration(g, v0=jnp.zeros(S + 1))
    with pytest.raises(ValueError, match="rows summing to 1"):
        dp.markov_chain_values(np.ones((3, 3)), np.zeros(3), 0.9)
    with pytest.raises(ValueError, match="gamma must be"):
        dp.markov_chain_values(np.eye(3), np.zeros(3), 1.5)
    with pytest.raises(ValueError, match="method"):
        dp.markov_chain_values(np.eye(3), np.zeros(3), 0.5, method="lu")
    with pytest.raises(TypeError, match="TabularMDP or SparseMDP"):
        dp.value_iteration({"P": 1})
