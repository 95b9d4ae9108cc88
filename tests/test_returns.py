"""Returns / advantages (jaxrl.returns) and losses (jaxrl.losses) against plain Python loops."""

from __future__ import annotations

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl import losses, returns
from jaxrl.nets.distributions import Categorical, DiagGaussian, TanhGaussian

GAMMA, LAM = 0.9, 0.8


# --------------------------------------------------------------------------- references


def ref_gae(r, v, nv, term, trunc, gamma, lam):
    adv, nxt = np.zeros(len(r)), 0.0
    for t in reversed(range(len(r))):
        delta = r[t] + gamma * (0.0 if term[t] else nv[t]) - v[t]
        cont = 0.0 if (term[t] or trunc[t]) else 1.0
        adv[t] = nxt = delta + gamma * lam * cont * nxt
    return adv


def ref_n_step(r, nv, term, trunc, gamma, n):
    """Forward sums: stop at termination (no bootstrap), bootstrap at truncation/end/n."""
    horizon, out = len(r), np.zeros(len(r))
    for t in range(horizon):
        g, disc = 0.0, 1.0
        for k in range(t, horizon):
            g += disc * r[k]
            disc *= gamma
            if term[k]:
                break
            if trunc[k] or k == horizon - 1 or k - t + 1 == n:
                g += disc * nv[k]
                break
        out[t] = g
    return out


def ref_lambda(r, nv, term, trunc, gamma, lam):
    """Episode-wise weighting of n-step returns (Sutton & Barto eq. 12.3)."""
    horizon, out = len(r), np.zeros(len(r))
    for t in range(horizon):
        end = t
        while not (term[end] or trunc[end] or end == horizon - 1):
            end += 1
        m = end - t + 1
        g = [ref_n_step(r, nv, term, trunc, gamma, n)[t] for n in range(1, m + 1)]
        out[t] = (
            sum((1 - lam) * lam ** (n - 1) * g[n - 1] for n in range(1, m))
            + lam ** (m - 1) * g[m - 1]
        )
    return out


def random_trajectory(seed: int, horizon: int = 13):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=horizon).astype(np.float32)
    v = rng.normal(size=horizon).astype(np.float32)
    nv = rng.normal(size=horizon).astype(np.float32)
    end = rng.random(horizon) < 0.3
    term = end & (rng.random(horizon) < 0.5)
    term[3], term[7] = True, False  # every trajectory has both kinds of episode end
    trunc = (end | (np.arange(horizon) == 7)) & ~term
    return r, v, nv, term, trunc


# --------------------------------------------------------------------------- returns


class ReturnsVariantsTest(chex.TestCase):
    """The returns math with and without ``jit`` (chex variants) against the loops."""

    @chex.variants(with_jit=True, without_jit=True)
    def test_returns_match_loops(self):
        r, v, nv, term, trunc = random_trajectory(4)
        gae = self.variant(returns.gae_advantages)(r, v, nv, term, trunc, GAMMA, LAM)
        np.testing.assert_allclose(gae, ref_gae(r, v, nv, term, trunc, GAMMA, LAM), atol=1e-5)
        lam = self.variant(returns.lambda_returns)(r, nv, term, trunc, GAMMA, LAM)
        np.testing.assert_allclose(lam, ref_lambda(r, nv, term, trunc, GAMMA, LAM), atol=1e-5)
        n_step = self.variant(functools.partial(returns.n_step_returns, n=3))
        np.testing.assert_allclose(
            n_step(r, nv, term, trunc, GAMMA), ref_n_step(r, nv, term, trunc, GAMMA, 3), atol=1e-5
        )

    @chex.variants(with_jit=True, without_jit=True)
    def test_discounted_sum_by_hand(self):
        # r = 1, 2, 3 with discounts 0.5, 0 (terminal), 0.5 and bootstrap 4:
        # G_2 = 3 + 0.5 * 4 = 5, G_1 = 2 + 0 * 5 = 2, G_0 = 1 + 0.5 * 2 = 2.
        g = self.variant(returns.discounted_sum)(
            jnp.array([1.0, 2.0, 3.0]), jnp.array([0.5, 0.0, 0.5]), jnp.float32(4.0)
        )
        np.testing.assert_allclose(g, [2.0, 2.0, 5.0])


def test_shape_errors_are_caught_at_the_boundary():
    r, v, nv, term, trunc = random_trajectory(0)
    with pytest.raises(AssertionError):  # a [T, B] batch must be vmapped, not passed whole
        returns.gae_advantages(r[:, None], v[:, None], nv[:, None], term, trunc, GAMMA, LAM)
    with pytest.raises(AssertionError):  # mismatched lengths
        returns.lambda_returns(r, nv[:-1], term, trunc, GAMMA, LAM)
    with pytest.raises(AssertionError):
        returns.discounted_sum(r, r, jnp.zeros(2))
    with pytest.raises(AssertionError):
        losses.value_loss(jnp.zeros(4), jnp.zeros(5))
    with pytest.raises(AssertionError):
        losses.policy_gradient_loss(jnp.zeros(4), jnp.zeros(4), jnp.ones(3, bool))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gae_matches_loop(seed):
    r, v, nv, term, trunc = random_trajectory(seed)
    expected = ref_gae(r, v, nv, term, trunc, GAMMA, LAM)
    got = returns.gae_advantages(r, v, nv, term, trunc, GAMMA, LAM)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
    jitted = jax.jit(returns.gae_advantages)(r, v, nv, term, trunc, GAMMA, LAM)
    np.testing.assert_allclose(jitted, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("n", [1, 2, 3, 20])
def test_n_step_matches_loop(n):
    for seed in range(3):
        r, _, nv, term, trunc = random_trajectory(seed)
        expected = ref_n_step(r, nv, term, trunc, GAMMA, n)
        got = returns.n_step_returns(r, nv, term, trunc, GAMMA, n)
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_lambda_and_discounted_returns_match_loops():
    for seed in range(3):
        r, _, nv, term, trunc = random_trajectory(seed)
        got = returns.lambda_returns(r, nv, term, trunc, GAMMA, LAM)
        np.testing.assert_allclose(got, ref_lambda(r, nv, term, trunc, GAMMA, LAM), atol=1e-5)
        mc = returns.discounted_returns(r, nv, term, trunc, GAMMA)
        np.testing.assert_allclose(mc, ref_n_step(r, nv, term, trunc, GAMMA, 10**6), atol=1e-5)
        td0 = returns.lambda_returns(r, nv, term, trunc, GAMMA, 0.0)
        np.testing.assert_allclose(td0, ref_n_step(r, nv, term, trunc, GAMMA, 1), atol=1e-5)


def test_gae_plus_value_is_lambda_return_for_consistent_values():
    r, v, _, term, trunc = random_trajectory(3)
    rng = np.random.default_rng(7)
    # next_value_t = value_{t+1} wherever the episode continues; anything at episode ends
    nv = np.where(term | trunc, rng.normal(size=len(r)), np.append(v[1:], 0.5))
    adv = returns.gae_advantages(r, v, nv, term, trunc, GAMMA, LAM)
    lam_ret = returns.lambda_returns(r, nv, term, trunc, GAMMA, LAM)
    np.testing.assert_allclose(adv + v, lam_ret, rtol=1e-5, atol=1e-5)


def test_hand_computed_termination_vs_truncation():
    # Two 2-step episodes, reward 1 per step; the first terminates, the second truncates
    # with V(final_obs) = 10. The segment ends with the second episode.
    r = np.ones(4, np.float32)
    nv = np.array([0.0, 5.0, 0.0, 10.0], np.float32)  # nv[1] is ignored (terminal)
    term = np.array([False, True, False, False])
    trunc = np.array([False, False, False, True])
    g = returns.discounted_returns(r, nv, term, trunc, 0.5)
    np.testing.assert_allclose(g, [1.5, 1.0, 1.0 + 0.5 * 6.0, 6.0])
    # treating the truncation as termination would give [1.5, 1.0, 1.5, 1.0]
    r_sum, disc, last = returns.n_step_bootstrap(r, term, trunc, 0.5, 2)
    np.testing.assert_allclose(r_sum, [1.5, 1.0, 1.5, 1.0])
    np.testing.assert_allclose(disc, [0.0, 0.0, 0.25, 0.5])
    np.testing.assert_array_equal(last, [1, 1, 3, 3])


def test_vmap_over_batch_and_traced_gamma():
    trajs = [random_trajectory(s) for s in range(4)]
    stacked = [np.stack(x, axis=1) for x in zip(*trajs, strict=True)]  # [T, B]
    gammas = jnp.array([0.5, 0.9, 0.99, 1.0])

    def per_env(r, v, nv, te, tr, gamma):
        return returns.gae_advantages(r, v, nv, te, tr, gamma, LAM)

    got = jax.jit(jax.vmap(per_env, in_axes=(1, 1, 1, 1, 1, 0), out_axes=1))(*stacked, gammas)
    for b, traj in enumerate(trajs):
        np.testing.assert_allclose(
            got[:, b], ref_gae(*traj, float(gammas[b]), LAM), rtol=1e-5, atol=1e-5
        )


def test_n_step_rejects_bad_n():
    r, _, _, term, trunc = random_trajectory(0)
    with pytest.raises(ValueError, match="n must be"):
        returns.n_step_bootstrap(r, term, trunc, GAMMA, 0)


# --------------------------------------------------------------------------- losses


def test_ppo_clip_loss_hand_values():
    adv = jnp.array([1.0, 1.0, -1.0, -1.0])
    old = jnp.zeros(4)
    logp = jnp.log(jnp.array([1.5, 0.9, 1.5, 0.5]))  # ratios
    loss, aux = losses.ppo_clip_loss(logp, old, adv, 0.2)
    # min(r A, clip(r) A): 1.2, 0.9, -1.5, -0.8  -> mean 0.05 -> loss -0.05/... (negated)
    np.testing.assert_allclose(loss, -np.mean([1.2, 0.9, -1.5, -0.8]), rtol=1e-6)
    np.testing.assert_allclose(aux["clip_fraction"], 0.75)
    # gradient flows only through unclipped terms: d/dlogp = -ratio * A / 4 there
    grad = jax.grad(lambda lp: losses.ppo_clip_loss(lp, old, adv, 0.2)[0])(logp)
    np.testing.assert_allclose(grad, [0.0, -0.9 / 4, 1.5 / 4, 0.0], rtol=1e-6, atol=1e-7)


def test_policy_gradient_and_value_losses_masked():
    logp = jnp.array([-1.0, -2.0, -3.0])
    adv = jnp.array([2.0, 1.0, 100.0])
    mask = jnp.array([True, True, False])
    np.testing.assert_allclose(losses.policy_gradient_loss(logp, adv, mask), 2.0)
    grad = jax.grad(lambda a: losses.policy_gradient_loss(logp, a, mask))(adv)
    np.testing.assert_array_equal(grad, 0.0)  # advantages are constants
    np.testing.assert_allclose(
        losses.value_loss(jnp.array([1.0, 3.0]), jnp.array([0.0, 1.0])), 1.25
    )
    a = jnp.array([1.0, 2.0, 3.0, 1000.0])
    z = losses.normalize_advantages(a, jnp.array([1, 1, 1, 0]))
    np.testing.assert_allclose(z[:3], [-1.2247449, 0.0, 1.2247449], rtol=1e-5)


# --------------------------------------------------------------------------- distributions


def test_distributions_log_prob_entropy():
    logits = jnp.log(jnp.array([[0.2, 0.8], [0.5, 0.5]]))
    cat = Categorical(logits)
    np.testing.assert_allclose(cat.log_prob(jnp.array([1, 0])), np.log([0.8, 0.5]), rtol=1e-6)
    np.testing.assert_allclose(
        cat.entropy(), [-(0.2 * np.log(0.2) + 0.8 * np.log(0.8)), np.log(2)], rtol=1e-6
    )
    np.testing.assert_array_equal(cat.mode(), [1, 0])

    mean, log_std = jnp.array([0.5, -1.0]), jnp.log(jnp.array([2.0, 0.5]))
    gauss = DiagGaussian(mean, log_std)
    x = jnp.array([1.0, 0.0])
    expected = sum(
        -0.5 * ((xi - m) / s) ** 2 - np.log(s * np.sqrt(2 * np.pi))
        for xi, m, s in zip([1.0, 0.0], [0.5, -1.0], [2.0, 0.5], strict=True)
    )
    np.testing.assert_allclose(gauss.log_prob(x), expected, rtol=1e-6)
    np.testing.assert_allclose(
        gauss.entropy(), np.sum(0.5 * np.log(2 * np.pi * np.e * np.array([4.0, 0.25]))), rtol=1e-6
    )


def test_tanh_gaussian_log_prob_is_change_of_variables():
    dist = TanhGaussian(jnp.array([0.3, -2.0]), jnp.array([0.1, -0.5]))
    a, logp = dist.sample_and_log_prob(jax.random.key(0))
    assert np.all(np.abs(a) < 1)
    u = np.arctanh(np.asarray(a, np.float64))
    base = DiagGaussian(dist.mean, dist.log_std).log_prob(jnp.asarray(u, jnp.float32))
    expected = float(base) - np.sum(np.log(1 - np.tanh(u) ** 2))
    np.testing.assert_allclose(logp, expected, rtol=1e-4)
    np.testing.assert_allclose(dist.log_prob(a), logp, rtol=1e-4)
    # a density on (-1, 1): numerically integrates to 1 in 1-D
    one = TanhGaussian(jnp.array([0.4]), jnp.array([-0.3]))
    grid = jnp.linspace(-1 + 1e-6, 1 - 1e-6, 20_001)[:, None]
    density = jnp.exp(one.log_prob(grid, eps=1e-7))
    np.testing.assert_allclose(jnp.trapezoid(density, grid[:, 0]), 1.0, atol=1e-3)
    # large pre-squash values stay finite
    far = TanhGaussian(jnp.array([30.0]), jnp.array([0.0]))
    assert np.isfinite(far.sample_and_log_prob(jax.random.key(1))[1])
