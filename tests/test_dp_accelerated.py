"""Krylov inexact PI, anchored VI, Anderson VI and memory estimates (jaxrl.dp), float64 on CPU."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import tabular as T
from jaxrl import dp
from jaxrl.dp import accelerated, krylov, memory

S, A = 8, 3


def garnet(seed=0, gamma=0.9):
    return T.garnet(jax.random.key(seed), S, A, 3, gamma)


def grid(gamma=0.99, n=6):
    return T.open_grid_sparse(n, gamma=gamma)


NEW = {
    "anchored": dp.anchored_value_iteration,
    "anderson": dp.anderson_value_iteration,
    "ipi_gmres": dp.inexact_policy_iteration,
    "ipi_bicgstab": lambda m, **kw: dp.inexact_policy_iteration(m, krylov="bicgstab", **kw),
}


def exact_gap(mdp, policy, v_star):
    return float(np.max(np.asarray(v_star) - np.asarray(dp.policy_evaluation_exact(mdp, policy))))


@pytest.mark.parametrize("name", sorted(NEW))
def test_new_solvers_agree_with_policy_iteration(name):
    with jax.enable_x64(True):
        mdp = garnet()
        ref = dp.policy_iteration(mdp)
        res = NEW[name](mdp, tol=1e-11)
        assert bool(res.converged)
        np.testing.assert_allclose(res.values, ref.values, atol=1e-9)
        np.testing.assert_array_equal(res.policy, ref.policy)
        # Bellman optimality of the values, by NumPy
        P, R = np.asarray(mdp.P), np.asarray(mdp.R)
        q = np.einsum("sat,sat->sa", P, R + 0.9 * np.asarray(res.values)[None, None, :])
        np.testing.assert_allclose(q.max(1), res.values, atol=1e-9)


@pytest.mark.parametrize("name", sorted(NEW))
def test_span_certificate_by_exact_evaluation_and_dense_equals_sparse(name):
    """Slow-mixing grid at gamma 0.99: the returned policy is eps-optimal (exact evaluation);
    the dense model gives the same result as the sparse one."""
    with jax.enable_x64(True):
        sp = grid(0.99)
        mdp = T.to_dense(sp)
        v_star = dp.policy_iteration(mdp).values
        eps = 0.5
        res = NEW[name](sp, tol=eps, stop="span")
        assert bool(res.converged) and float(res.error_bound) < eps
        gap = exact_gap(mdp, res.policy, v_star)
        assert -1e-9 <= gap <= float(res.error_bound) + 1e-9
        vi = dp.value_iteration(sp, tol=eps, stop="span")
        if name != "anchored":  # the accelerated ones need fewer backups than plain VI here
            assert int(res.iterations) < int(vi.iterations)
        dense = NEW[name](mdp, tol=eps, stop="span")
        np.testing.assert_allclose(dense.values, res.values, rtol=1e-9)
        np.testing.assert_array_equal(dense.policy, res.policy)
        assert abs(int(dense.iterations) - int(res.iterations)) <= 1


@pytest.mark.parametrize("name", sorted(NEW))
def test_batch_equals_single(name):
    with jax.enable_x64(True):
        mdps = T.stack([garnet(seed) for seed in range(3)])
        batch = jax.jit(jax.vmap(lambda m: NEW[name](m, tol=1e-10)))(mdps)
        for i in range(3):
            one = NEW[name](jax.tree.map(lambda x, i=i: x[i], mdps), tol=1e-10)
            np.testing.assert_allclose(batch.values[i], one.values, atol=1e-12)
            np.testing.assert_array_equal(batch.policy[i], one.policy)
            assert int(batch.iterations[i]) == int(one.iterations)
            assert int(batch.evaluation_sweeps[i]) == int(one.evaluation_sweeps)


@pytest.mark.parametrize("name", ["anchored", "anderson", "ipi_gmres"])
def test_jit_equals_no_jit(name):
    with jax.enable_x64(True):
        mdp = garnet(1)
        jitted = NEW[name](mdp, tol=1e-4)
        with jax.disable_jit():
            eager = NEW[name](mdp, tol=1e-4)
        np.testing.assert_allclose(eager.values, jitted.values, atol=1e-12)
        assert int(eager.iterations) == int(jitted.iterations)


def test_anchored_and_anderson_at_gamma_one_episodic():
    with jax.enable_x64(True):
        mdp = T.sutton_barto_4x4()  # gamma 1, terminal corners
        ref = dp.policy_iteration(mdp)
        res = dp.anderson_value_iteration(mdp, tol=1e-10)
        assert bool(res.converged)
        np.testing.assert_allclose(res.values, ref.values, atol=1e-8)
        # Halpern's O(1/k) residual: tol 1e-4 takes ~1e4 backups; values within 1e-3 of v*
        res = dp.anchored_value_iteration(mdp, tol=1e-4)
        assert bool(res.converged) and int(res.iterations) > 1000
        np.testing.assert_allclose(res.values, ref.values, atol=1e-3)


def test_anchor_weight_closed_form():
    with jax.enable_x64(True):
        for g in (0.5, 0.9, 0.999):
            for k in (0, 1, 2, 7, 50):
                want = 1.0 / sum(g ** (-2 * i) for i in range(k + 1))
                got = float(accelerated.anchor_weight(jnp.asarray(g), k))
                assert got == pytest.approx(want, rel=1e-10)
        assert float(accelerated.anchor_weight(jnp.asarray(1.0), 4)) == pytest.approx(0.2)
        assert float(accelerated.anchor_weight(jnp.asarray(0.99), 100_000)) == 0.0  # no overflow


def test_anderson_weights_and_safeguard():
    with jax.enable_x64(True):
        # two residuals f and -f: the affine combination 1/2 f + 1/2 (-f) = 0 is the minimiser
        f = jnp.array([[1.0, 2.0], [-1.0, -2.0], [5.0, 5.0]])
        weights = jax.jit(accelerated.anderson_weights)  # one program (eagerly: op by op)
        alpha = weights(f, jnp.array([True, True, False]), 1e-12)
        np.testing.assert_allclose(alpha, [0.5, 0.5, 0.0], atol=1e-12)
        # a point whose residual exceeds the accepted one is rejected: fallback to u_acc
        mdp = garnet()
        update = jax.jit(accelerated._anderson_update(mdp, "norm", 1e-10))
        st = accelerated.AndersonState(
            v=jnp.ones((3, S)), tv=jnp.ones((3, S)), filled=jnp.array([True, True, False]),
            slot=jnp.asarray(2), u_acc=jnp.full((S,), 7.0), res_acc=jnp.asarray(0.1),
            forced=jnp.asarray(False), rejected=jnp.asarray(0),
        )  # fmt: skip
        v_prev, u = jnp.zeros(S), jnp.ones(S)  # residual 1 > 0.1
        v, new, _ = update(None, u, v_prev, st, 5)
        np.testing.assert_array_equal(v, st.u_acc)
        assert bool(new.forced) and int(new.rejected) == 1 and not bool(new.filled.any())
        v, new2, _ = update(None, u, v_prev, new, 6)  # the fallback point is always accepted
        assert not bool(new2.forced) and int(new2.filled.sum()) == 1
        np.testing.assert_array_equal(v, u)  # one pair in memory: alpha = [1], v = T v


@pytest.mark.parametrize("method", ["gmres", "bicgstab"])
def test_krylov_solvers_match_numpy(method):
    with jax.enable_x64(True):
        rng = np.random.default_rng(0)
        n = 30
        P = rng.random((n, n))
        P /= P.sum(1, keepdims=True)
        M = np.eye(n) - 0.95 * P  # an (I - gamma P) system: nonsymmetric, nonsingular
        b = rng.random(n)
        Mj = jnp.asarray(M)

        def matvec(x):
            return Mj @ x

        x0 = jnp.zeros(n)
        if method == "gmres":
            solve = lambda b, x0: krylov.gmres(matvec, b, x0, 1e-10, 300, 10)  # noqa: E731
        else:
            solve = lambda b, x0: krylov.bicgstab(matvec, b, x0, 1e-10, 300)  # noqa: E731
        out = jax.jit(solve)(jnp.asarray(b), x0)  # one program (eagerly: op by op)
        np.testing.assert_allclose(out.x, np.linalg.solve(M, b), atol=1e-8)
        assert float(out.residual) <= 1e-10 and 1 < int(out.matvecs) < 300
        assert float(out.residual) == pytest.approx(float(np.max(np.abs(b - M @ out.x))))


def test_ipi_counts_matvecs_and_beats_vi_on_slow_grid():
    with jax.enable_x64(True):
        sp = grid(0.999)
        eps = 1e-3 / (1 - 0.999)
        ipi = dp.inexact_policy_iteration(sp, tol=eps, stop="span")
        vi = dp.value_iteration(sp, tol=eps, stop="span")
        assert bool(ipi.converged) and bool(vi.converged)
        assert int(ipi.evaluation_sweeps) > 0 and int(vi.evaluation_sweeps) == 0
        work = int(ipi.iterations) * A + int(ipi.evaluation_sweeps)  # in P_pi-sweep units
        assert work < int(vi.iterations) * A


def test_memory_estimate_by_hand_and_fail_fast():
    est = dp.memory_estimate(10, 2)  # dense float32: P and R, terminal, init, gamma
    assert est.model_bytes == 2 * 10 * 2 * 10 * 4 + 10 * 5 + 4
    sp = dp.memory_estimate(100, 4, 8, dtype="float64")
    assert sp.model_bytes == 100 * 4 * 8 * (4 + 16) + 100 * 9 + 8
    assert sp.total_bytes == sp.model_bytes + sp.solver_bytes
    big = dp.memory_estimate(2**24, 4, 8, solver="anderson_value_iteration", memory=5)
    assert big.solver_bytes > dp.memory_estimate(2**24, 4, 8).solver_bytes
    dp.check_memory(est)  # tiny: fits
    with pytest.raises(ValueError, match=r"does not fit.*GiB free"):
        dp.check_memory(dp.memory_estimate(2**40, 4, 8, builder="garnet_sparse"))
    with pytest.raises(ValueError, match="does not fit"):
        dp.check_memory(est, free_bytes=1000)
    with pytest.raises(ValueError, match="solver"):
        dp.memory_estimate(10, 2, solver="nope")
    assert dp.device_free_bytes() > 0


def test_solvers_check_memory_before_tracing(monkeypatch):
    mdp = garnet()
    monkeypatch.setattr(memory, "CHECK_ABOVE_BYTES", 0)
    monkeypatch.setattr(memory, "device_free_bytes", lambda device=None: 100)
    for solve in (dp.value_iteration, dp.policy_iteration, *NEW.values()):
        with pytest.raises(ValueError, match="does not fit"):
            solve(mdp)


def test_bad_inputs():
    mdp = garnet()
    with pytest.raises(ValueError, match="forcing"):
        dp.inexact_policy_iteration(mdp, forcing=1.0)
    with pytest.raises(ValueError, match="krylov"):
        dp.inexact_policy_iteration(mdp, krylov="cg")
    with pytest.raises(ValueError, match="memory"):
        dp.anderson_value_iteration(mdp, memory=0)
    with pytest.raises(ValueError, match="regularization"):
        dp.anderson_value_iteration(mdp, regularization=-1.0)
    one = T.sutton_barto_4x4()
    for solve in NEW.values():
        with pytest.raises(ValueError, match="gamma < 1"):
            solve(one, stop="span")
        with pytest.raises(ValueError, match="batch"):
            solve(T.stack([mdp, mdp]))


@pytest.mark.parametrize("rows, cols, slip", [(5, 5, 0.2), (4, 7, 0.2), (3, 3, 0.0)])
def test_open_grid_sparse_equals_text_gridworld(rows, cols, slip):
    layout = ["." * cols] * rows
    mid = rows // 2
    layout[mid] = layout[mid][: cols // 2] + "G" + layout[mid][cols // 2 + 1 :]
    with jax.enable_x64(True):
        want = T.gridworld(layout, rewards={"G": 1.0}, slip=slip, gamma=0.9)
        got = T.to_dense(T.open_grid_sparse(rows, cols, slip=slip, gamma=0.9))
        for field in ("P", "R", "terminal", "init"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field), field)
    with pytest.raises(ValueError, match="rows"):
        T.open_grid_sparse(0)
    with pytest.raises(ValueError, match="slip"):
        T.open_grid_sparse(4, slip=1.5)
