"""Aggregation AMG for policy evaluation and iPI from the uniform policy (jaxrl.dp), float64."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from envs import tabular as T
from jaxrl import dp
from jaxrl.dp import multigrid as mg
from jaxrl.dp.backup import policy_chain

AMG = dict(preconditioner="amg", start="uniform")


def garnet(seed=0, gamma=0.9, S=8):
    return T.garnet(jax.random.key(seed), S, 3, 3, gamma)


def direct_values(model, policy):
    """``v_pi`` by scipy's sparse direct solve of ``(I - gamma P_pi) v = r_pi`` (terminal: 0)."""
    chain, r_pi = policy_chain(model, policy)
    term = np.asarray(model.terminal)
    S = model.num_states
    if hasattr(chain, "next_states"):
        cols, p = np.asarray(chain.next_states), np.asarray(chain.probs)
        rows = np.repeat(np.arange(S), cols.shape[1])
        P = sps.csr_matrix((p.ravel(), (rows, cols.ravel())), shape=(S, S))
    else:
        P = sps.csr_matrix(np.asarray(chain.P))
    P = sps.diags((~term).astype(float)) @ P @ sps.diags((~term).astype(float))
    A = sps.identity(S, format="csc") - float(model.gamma) * P.tocsc()
    return spla.spsolve(A, np.where(term, 0.0, np.asarray(r_pi)))


def test_amg_solve_matches_a_direct_solve():
    """Small coarse levels, so that these small models get a hierarchy of 1-3 levels."""
    with jax.enable_x64(True):
        grid = T.open_grid_sparse(12, slip=0.2, gamma=0.999)
        gar = T.garnet_sparse(jax.random.key(3), 300, 4, 5, 0.99)
        episodic = T.to_sparse(T.sutton_barto_4x4().replace(gamma=jnp.asarray(0.95)))
        rng = np.random.default_rng(0)
        small = dp.AMGOptions(coarse_size=4)
        for model, kinds in ((grid, "u"), (gar, "d"), (T.to_dense(episodic), "d")):
            S, A = model.num_states, model.num_actions
            hierarchy = dp.amg_setup(model, small)
            assert len(hierarchy.levels) >= 1
            det = jnp.asarray(rng.integers(0, A, S), jnp.int32)
            for policy in [{"u": dp.uniform_policy(model), "d": det}[k] for k in kinds]:
                out = dp.policy_evaluation_amg(model, policy, 1e-9, amg=small, hierarchy=hierarchy)
                want = direct_values(model, policy)
                assert bool(out.converged) and float(out.residual) <= 1e-9
                scale = 1e-9 / (1 - float(model.gamma))  # ||v - v_pi|| <= res / (1 - gamma)
                np.testing.assert_allclose(out.values, want, atol=scale, rtol=0)
        assert float(jnp.max(jnp.abs(out.values[np.asarray(episodic.terminal)]))) == 0.0


@partial(jax.jit, static_argnames="width")
def aggregates(cols, vals, width):
    return mg.pairwise_aggregates(*mg.symmetric_strength(cols, vals, width))


def test_pairwise_aggregates_halve_any_graph():
    with jax.enable_x64(True):
        # a path 0 - 1 - 2 - 3 - 4 - 5 with unit couplings: intervals of >= 2 nodes
        n = 6
        cols = jnp.array([[max(i - 1, 0), min(i + 1, n - 1)] for i in range(n)], jnp.int32)
        agg = np.asarray(aggregates(cols, -jnp.ones((n, 2)), 2))
        assert agg.max() < 3 and np.bincount(agg).min() >= 2
        assert (np.diff(agg) != 0).sum() == agg.max()  # each aggregate is one interval
        # a Garnet's directed random graph and a grid: every aggregate but one has >= 2 nodes
        for model in (T.garnet_sparse(jax.random.key(1), 101, 4, 3, 0.9),
                      T.open_grid_sparse(9, gamma=0.9)):  # fmt: skip
            S = model.num_states
            vals, _ = mg.fine_entries(model, dp.uniform_policy(model))
            cols = model.next_states.reshape(S, -1)
            agg = np.asarray(aggregates(cols, vals, 8))
            sizes = np.bincount(agg)
            assert agg.max() < (S + 1) // 2 and sizes.min() >= 1 and (sizes == 1).sum() <= 1


def test_galerkin_operator_by_hand_and_lumping_keeps_row_sums():
    with jax.enable_x64(True):
        rng = np.random.default_rng(1)
        n, w, n_c = 10, 4, 4
        cols = jnp.asarray(rng.integers(0, n, (n, w)), jnp.int32)
        vals = jnp.asarray(-rng.random((n, w)))
        diag = jnp.asarray(1.0 + rng.random(n))
        agg = jnp.asarray([0, 0, 1, 1, 1, 2, 2, 3, 3, 0], jnp.int32)
        A = np.diag(np.asarray(diag))
        np.add.at(
            A, (np.repeat(np.arange(n), w), np.asarray(cols).ravel()), np.asarray(vals).ravel()
        )
        R = np.zeros((n_c, n))
        R[np.asarray(agg), np.arange(n)] = 1.0
        want = R @ A @ R.T

        def dense(level, vals_c, diag_c):
            out = np.diag(np.asarray(diag_c))
            np.add.at(out, (np.repeat(np.arange(n_c), level.cols.shape[1]),
                            np.asarray(level.cols).ravel()), np.asarray(vals_c).ravel())  # fmt: skip
            return out

        full = mg.galerkin_pattern(cols, vals, diag, agg, n_c, n_c)  # room for every entry
        np.testing.assert_allclose(dense(*full), want, atol=1e-12)
        lumped = dense(*mg.galerkin_pattern(cols, vals, diag, agg, n_c, 1))  # one per row
        np.testing.assert_allclose(lumped.sum(1), want.sum(1), atol=1e-12)
        assert (np.count_nonzero(lumped - np.diag(np.diag(lumped)), axis=1) <= 1).all()


def test_ipi_from_the_uniform_policy_agrees_with_pi_and_vi():
    with jax.enable_x64(True):
        grid = T.open_grid_sparse(6, gamma=0.99)
        plain = dict(start="uniform")  # the stochastic start without a preconditioner
        levels = dict(AMG, amg=dp.AMGOptions(coarse_size=4))  # a 2-level hierarchy
        for model, kw in ((garnet(), AMG), (T.to_sparse(garnet(1)), plain), (grid, levels)):
            dense = model if isinstance(model, T.TabularMDP) else T.to_dense(model)
            ref = dp.policy_iteration(dense)
            vi = dp.value_iteration(model, tol=1e-11)
            res = dp.inexact_policy_iteration(model, tol=1e-10, **kw)
            assert bool(res.converged)
            np.testing.assert_allclose(res.values, ref.values, atol=1e-8)
            np.testing.assert_allclose(res.values, vi.values, atol=1e-8)
            # optimal policy (the grid has ties: compare its values)
            v_pi = dp.policy_evaluation_exact(dense, res.policy)
            np.testing.assert_allclose(v_pi, ref.values, atol=1e-8)
            if model is not grid:
                np.testing.assert_array_equal(res.policy, ref.policy)


@pytest.mark.parametrize("gamma", [0.999, 0.9999])
def test_span_certificate_by_exact_evaluation_dense_and_sparse(gamma):
    with jax.enable_x64(True):
        sp = T.open_grid_sparse(12, slip=0.2, gamma=gamma)
        mdp = T.to_dense(sp)
        v_star = dp.policy_iteration(mdp).values
        eps = 1e-3 / (1 - gamma)
        kw = dict(AMG, amg=dp.AMGOptions(coarse_size=16))  # 144 -> 36 -> 9 states
        res = dp.inexact_policy_iteration(sp, tol=eps, stop="span", **kw)
        assert bool(res.converged) and float(res.error_bound) < eps
        gap = float(jnp.max(v_star - dp.policy_evaluation_exact(mdp, res.policy)))
        assert -1e-9 <= gap <= float(res.error_bound) + 1e-9
        vi = dp.value_iteration(sp, tol=eps, stop="span")
        assert int(res.iterations) * 10 < int(vi.iterations)  # not bound by the diameter
        dense = dp.inexact_policy_iteration(mdp, tol=eps, stop="span", **AMG)  # dense pattern
        assert bool(dense.converged) and float(dense.error_bound) < eps
        gap = float(jnp.max(v_star - dp.policy_evaluation_exact(mdp, dense.policy)))
        assert gap <= float(dense.error_bound) + 1e-9


def test_batch_equals_single_and_a_shared_hierarchy():
    with jax.enable_x64(True):
        mdps = T.stack([garnet(seed) for seed in range(3)])
        solve = lambda m: dp.inexact_policy_iteration(m, tol=1e-10, **AMG)  # noqa: E731
        batch = jax.jit(jax.vmap(solve))(mdps)
        for i in range(3):
            one = solve(jax.tree.map(lambda x, i=i: x[i], mdps))
            np.testing.assert_allclose(batch.values[i], one.values, atol=1e-12)
            np.testing.assert_array_equal(batch.policy[i], one.policy)
            assert int(batch.iterations[i]) == int(one.iterations)
        # one hierarchy for a batch over gamma (same transitions)
        grid = T.open_grid_sparse(8, gamma=0.99)
        H = dp.amg_setup(grid)
        gammas = jnp.array([0.9, 0.99, 0.999])

        def at(g):
            m = grid.replace(gamma=g)
            return dp.inexact_policy_iteration(m, 1e-3 / (1 - g), stop="span", hierarchy=H, **AMG)

        res = jax.jit(jax.vmap(at))(gammas)
        assert bool(res.converged.all()) and (res.error_bound < 1e-3 / (1 - gammas)).all()
        assert (jnp.max(res.values, axis=1) > 0.3 / (1 - gammas)).all()  # near the goal


def steps_to_solve(n, gamma=0.9999, tol=1e-6):
    grid = T.open_grid_sparse(n, slip=0.2, gamma=gamma)
    out = dp.policy_evaluation_amg(grid, dp.uniform_policy(grid), tol=tol, max_iters=400)
    assert bool(out.converged)
    return (int(out.matvecs) - 1) // (dp.AMGOptions().fine_matvecs + 1)


def test_iteration_counts_stay_flat_as_the_grid_grows():
    """Uniform random walk at gamma 0.9999: GMRES steps with the V-cycle, 32^2 -> 128^2."""
    with jax.enable_x64(True):
        steps = {n: steps_to_solve(n) for n in (32, 64)}
        assert steps[64] <= 1.25 * steps[32], steps
        assert steps[32] <= 20, steps
        # without the preconditioner GMRES needs far more matvecs already at 32^2
        grid = T.open_grid_sparse(32, slip=0.2, gamma=0.9999)
        chain, r_pi = policy_chain(grid, dp.uniform_policy(grid))
        from jaxrl.dp.krylov import _policy_system, gmres

        matvec, b = _policy_system(grid, chain, r_pi)
        plain = jax.jit(lambda b: gmres(matvec, b, jnp.zeros_like(b), 1e-6, 2000, 20))(b)
        assert int(plain.matvecs) > 10 * (steps[32] + 1)


@pytest.mark.heavy
def test_iteration_counts_at_128_and_256():
    with jax.enable_x64(True):
        base = steps_to_solve(32)
        assert steps_to_solve(128) <= 1.5 * base and steps_to_solve(256) <= 1.8 * base


def test_memory_estimate_counts_the_hierarchy():
    plain = dp.memory_estimate(2**20, 4, 3, "inexact_policy_iteration")
    amg = dp.memory_estimate(2**20, 4, 3, "inexact_policy_iteration", preconditioner="amg")
    entries = 2**20 * (4 * 3 + 1)
    assert amg.solver_bytes - plain.solver_bytes >= entries * (4 + 14 * 4 + 3 * 4)


def test_amg_solvers_check_memory_before_tracing(monkeypatch):
    from jaxrl.dp import memory

    mdp = garnet()
    monkeypatch.setattr(memory, "CHECK_ABOVE_BYTES", 0)
    monkeypatch.setattr(memory, "device_free_bytes", lambda device=None: 100)
    with pytest.raises(ValueError, match="does not fit"):
        dp.inexact_policy_iteration(mdp, **AMG)
    with pytest.raises(ValueError, match="does not fit"):
        dp.policy_evaluation_amg(mdp, dp.uniform_policy(mdp))


def test_bad_inputs():
    mdp = garnet()
    with pytest.raises(ValueError, match="preconditioner"):
        dp.inexact_policy_iteration(mdp, preconditioner="ilu")
    with pytest.raises(ValueError, match="krylov='gmres'"):
        dp.inexact_policy_iteration(mdp, krylov="bicgstab", preconditioner="amg")
    with pytest.raises(ValueError, match="need preconditioner='amg'"):
        dp.inexact_policy_iteration(mdp, amg=dp.AMGOptions())
    with pytest.raises(ValueError, match="start"):
        dp.inexact_policy_iteration(mdp, start="random")
    with pytest.raises(ValueError, match="omega"):
        dp.AMGOptions(omega=0.0)
    with pytest.raises(ValueError, match="width"):
        dp.AMGOptions(width=0)
    with pytest.raises(ValueError, match="does not belong"):
        small = dp.AMGOptions(coarse_size=2)
        other = dp.amg_setup(garnet(S=12), small)
        dp.inexact_policy_iteration(mdp, hierarchy=other, amg=small, **AMG)
    with pytest.raises(ValueError, match="AMGOptions"):
        dp.amg_setup(mdp, options={"width": 4})
    with pytest.raises(ValueError, match="tol"):
        dp.policy_evaluation_amg(mdp, dp.uniform_policy(mdp), tol=0.0)
    with pytest.raises(ValueError, match="policy"):
        dp.policy_evaluation_amg(mdp, jnp.zeros(3, jnp.int32))
    with pytest.raises(ValueError, match="gamma < 1"):
        dp.inexact_policy_iteration(T.sutton_barto_4x4(), stop="span", **AMG)


def test_benchmark_targets_from_rows():
    """The dp_amg section's targets: set-up counted, VI at its cap gives a lower bound."""
    from experiments.bench import dp_amg

    cfg = dp_amg.FULL
    grid = dp_amg.name_of("grid", cfg["grid"])

    def row(problem, gamma, solver, seconds, converged=True, setup_s=None, S=1024**2, part=None):
        return dict(problem=problem, gamma=f"{gamma:g}", solver=solver, seconds=seconds, S=S,
                    converged=converged, setup_s=setup_s, part=part)  # fmt: skip

    rows = [row(grid, 0.999, "VI", 1.0), row(grid, 0.999, "iPI-AMG", 0.05, setup_s=0.05),
            row(grid, 0.9999, "VI", 8.0, converged=False),
            row(grid, 0.9999, "iPI-AMG", 0.3, setup_s=0.1),
            row("big", 0.99, "VI", 2.0, S=2**26, part="largest"),
            row("tb", 0.999, "pymdptoolbox VI", 50.0, S=4096), row("tb", 0.999, "VI", 0.1, S=4096),
            row("tb", 0.999, "iPI-AMG", 0.2, S=4096, setup_s=0.2)]  # fmt: skip
    t = dp_amg.targets(rows, cfg, quick=False)
    assert t["amg_vs_vi_0.999"]["value"] == pytest.approx(10.0)
    assert t["amg_vs_vi_0.999"]["status"] == "met"
    assert t["amg_vs_vi_0.9999"]["status"] == "pending"  # 20x, but VI did not finish
    assert t["amg_vs_vi_0.9999"]["lower_bound"]
    assert t["largest_under_30s"]["status"] == "met"
    assert t["vs_pymdptoolbox"]["value"] == pytest.approx(500.0)
    assert t["vs_pymdptoolbox"]["status"] == "met"
