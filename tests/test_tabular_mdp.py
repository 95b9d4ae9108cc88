"""Core tabular model: make_mdp / stack / sparse validation, TabularEnv sampling, Garnet,
and the Gymnasium toy-text adapter (our envs vs Gymnasium's, model and side by side)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.tabular import (
    SparseMDP,
    TabularEnv,
    TabularEnvState,
    cliff_walking,
    from_gymnasium,
    frozen_lake,
    garnet,
    garnet_from_seed,
    garnet_sparse,
    make_mdp,
    make_sparse_mdp,
    stack,
    to_dense,
    to_sparse,
)

try:
    import gymnasium as gym
except ImportError:  # optional (jaxrl[dev]); only the side-by-side tests need it
    gym = None
needs_gym = pytest.mark.skipif(gym is None, reason="gymnasium is not installed")

# chi-square critical values at p = 1e-4 (df -> value); seeds are fixed, so this is a
# regression check with a wide margin rather than a flaky statistical test.
CHI2_CRIT = {2: 18.4, 3: 21.1, 4: 23.5, 9: 33.7}
GARNET = (8, 2, 3)  # (S, A, branching): one shape, so one compile per garnet function


def chi2_stat(counts, probs) -> float:
    counts, probs = np.asarray(counts, np.float64), np.asarray(probs, np.float64)
    expected = counts.sum() * probs
    return float(np.sum((counts - expected) ** 2 / expected))


def small_model():
    """2 states, 2 actions, every row valid."""
    P = np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.3, 0.7]]])
    R = np.arange(8.0).reshape(2, 2, 2)
    return P, R


# ----------------------------------------------------------------------------- make_mdp


def _bad(P=None, R=None, gamma=0.9, **kw):
    P0, R0 = small_model()
    return dict(P=P0 if P is None else P, R=R0 if R is None else R, gamma=gamma, **kw)


def _with(arr, idx, value):
    arr = np.array(arr, np.float64)
    arr[idx] = value
    return arr


P0, R0 = small_model()
BAD_MDPS = [
    (_bad(P=np.ones((2, 2))), r"P must have shape \[S, A, S\]"),
    (_bad(P=np.ones((2, 2, 3)) / 3), r"P must have shape \[S, A, S\]"),
    (_bad(P=np.zeros((0, 1, 0))), "at least one state"),
    (_bad(P=[["a"]]), "P is not numeric"),
    (_bad(P=_with(P0, (0, 0, 0), np.nan)), "NaN"),
    (_bad(P=_with(_with(P0, (0, 1, 0), 1.5), (0, 1, 1), -0.5)), "negative probability"),
    (_bad(P=_with(P0, (1, 1, 1), 0.5)), r"P\[1, 1\] sums to 0.8"),
    (_bad(R=np.zeros((3,))), "R has shape"),
    (_bad(R=_with(R0, (1, 0, 1), np.inf)), "R must be finite"),
    (_bad(gamma=1.5), "gamma must be a scalar in"),
    (_bad(gamma=-0.1), "gamma must be a scalar in"),
    (_bad(gamma=[0.9, 0.9]), "gamma must be a scalar in"),
    (_bad(terminal=[True]), "terminal must have shape"),
    (_bad(terminal=[True, True]), "every state is terminal"),
    (_bad(init=[1.0]), "init must have shape"),
    (_bad(init=[1.5, -0.5]), "no valid initial distribution"),
    (_bad(init=[np.nan, 1.0]), "no valid initial distribution"),
    (_bad(init=[0.5, 0.6]), "init must sum to 1"),
]


@pytest.mark.parametrize("kwargs, match", BAD_MDPS)
def test_make_mdp_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_mdp(**kwargs)


def test_make_mdp_broadcasts_rewards_and_absorbs_terminals():
    P, R = small_model()
    m = make_mdp(P, R[:, :, 0], 0.5)  # [S, A] rewards
    np.testing.assert_array_equal(m.R, np.broadcast_to(R[:, :, :1], (2, 2, 2)))
    m = make_mdp(P, np.array([3.0, 4.0]), 0.5)  # [S] rewards (leaving s)
    np.testing.assert_array_equal(m.R[1], np.full((2, 2), 4.0))
    m = make_mdp(P, R, 0.5, terminal=[False, True])
    np.testing.assert_array_equal(m.P[1], [[0.0, 1.0], [0.0, 1.0]])
    np.testing.assert_array_equal(m.R[1], 0.0)
    np.testing.assert_array_equal(m.init, [1.0, 0.0])  # default: uniform over non-terminals
    np.testing.assert_allclose(m.expected_reward()[0], [0.5 * 0 + 0.5 * 1, 2.0])


def test_stack_checks_shapes():
    a = make_mdp(*small_model(), 0.9)
    with pytest.raises(ValueError, match="at least one MDP"):
        stack([])
    with pytest.raises(ValueError, match="equal shape"):
        stack([a, make_mdp(*random_dense(0, S=3, A=2), 0.9)])
    b = stack([a, a.replace(gamma=jnp.asarray(0.5))])
    assert b.P.shape == (2, 2, 2, 2) and b.num_states == 2 and b.num_actions == 2
    np.testing.assert_allclose(b.gamma, [0.9, 0.5])


# ----------------------------------------------------------------------------- sparse

NS = np.array([[[0, 1], [1, 1]], [[0, 1], [1, 0]]])
PS = np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.5, 0.5], [0.3, 0.7]]])
RS = np.zeros((2, 2, 2))
BAD_SPARSE = [
    (dict(next_states=NS[..., :1]), "must share shape"),
    (dict(next_states=NS + 1), r"integers in \[0, 2\)"),
    (dict(next_states=NS.astype(float)), "integers"),
    (dict(probs=_with(PS, (0, 0, 0), -0.5)), "non-negative"),
    (dict(probs=_with(PS, (0, 0, 0), np.nan)), "not NaN"),
    (dict(probs=_with(PS, (1, 1, 1), 0.1)), r"probs\[1, 1\] sums to"),
    (dict(rewards=_with(RS, (0, 0, 0), np.nan)), "rewards must be finite"),
    (dict(gamma=2.0), "gamma must be a scalar"),
    (dict(terminal=[True]), "terminal must have shape"),
    (dict(terminal=[True, True]), "every state is terminal"),
    (dict(init=[0.2, 0.2]), "init must be a distribution"),
    (dict(init=[-1.0, 2.0]), "init must be a distribution"),
    pytest.param(
        dict(init=[np.nan, 1.0]),
        "init must be a distribution",
    ),
]


@pytest.mark.parametrize("kwargs, match", BAD_SPARSE)
def test_make_sparse_mdp_rejects_bad_input(kwargs, match):
    args = dict(next_states=NS, probs=PS, rewards=RS, gamma=0.9) | kwargs
    with pytest.raises(ValueError, match=match):
        make_sparse_mdp(**args)


def test_make_sparse_mdp_absorbs_terminals():
    sp = make_sparse_mdp(NS, PS, RS + 1.0, 0.9, terminal=[False, True])
    np.testing.assert_array_equal(sp.next_states[1], [[1, 1], [1, 1]])
    np.testing.assert_array_equal(sp.probs[1], [[1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(sp.rewards[1], 0.0)
    np.testing.assert_array_equal(to_dense(sp).P[0, 0], [0.5, 0.5])


def random_dense(seed: int, S: int = 6, A: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) * (rng.random((S, A, S)) < 0.5)
    P[..., 0] += 0.1  # at least one successor
    return P / P.sum(-1, keepdims=True), rng.normal(size=(S, A, S))


def test_to_sparse_to_dense_round_trip():
    P, R = random_dense(0)
    m = make_mdp(P, R, 0.9, terminal=[False] * 5 + [True])
    sp = to_sparse(m)
    assert sp.num_successors == int((np.asarray(m.P) > 0).sum(-1).max())
    back = to_dense(sp)
    np.testing.assert_allclose(back.P, m.P, atol=1e-7)
    np.testing.assert_allclose(back.R, np.where(np.asarray(m.P) > 0, m.R, 0.0), atol=1e-6)
    np.testing.assert_array_equal(back.terminal, m.terminal)
    # padding slots: probability 0, pointing at s itself
    pad = np.asarray(sp.probs) == 0
    s_idx = np.broadcast_to(np.arange(6)[:, None, None], pad.shape)
    np.testing.assert_array_equal(np.asarray(sp.next_states)[pad], s_idx[pad])
    with pytest.raises(ValueError, match="num_successors"):
        to_sparse(m, num_successors=1)
    wide = to_sparse(m, num_successors=6)
    np.testing.assert_array_equal(wide.probs[..., : sp.num_successors], sp.probs)
    np.testing.assert_array_equal(wide.probs[..., sp.num_successors :], 0.0)
    # batched: to_sparse of a stack == stack of to_sparse (same K)
    m2 = make_mdp(*random_dense(1), 0.5)
    k = max(to_sparse(m).num_successors, to_sparse(m2).num_successors)
    batched = to_sparse(stack([m, m2]), num_successors=k)
    one = to_sparse(m2, num_successors=k)
    np.testing.assert_allclose(batched.probs[1], one.probs)
    np.testing.assert_array_equal(batched.next_states[1], one.next_states)


# ----------------------------------------------------------------------------- TabularEnv


def test_tabular_env_rejects_bad_input():
    m = make_mdp(*small_model(), 0.9)
    with pytest.raises(TypeError, match="TabularMDP or SparseMDP"):
        TabularEnv(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="vmap over params"):
        TabularEnv(stack([m, m]))
    with pytest.raises(ValueError, match="max_steps_in_episode"):
        TabularEnv(m, max_steps_in_episode=0)
    with pytest.raises(ValueError, match="params_for"):
        TabularEnv(m).params_for(make_mdp(*random_dense(0, S=3, A=2), 0.9))


@pytest.fixture(scope="module")
def sampled_env():
    P, R = random_dense(3, S=5, A=2)
    P[2, 1] = [0.05, 0.15, 0.2, 0.25, 0.35]
    init = np.array([0.1, 0.2, 0.3, 0.4, 0.0])
    m = make_mdp(P, R, 0.9, init=init)
    return TabularEnv(m), m


def test_tabular_env_sampling_matches_model(sampled_env):
    env, m = sampled_env
    n = 20_000
    keys = jax.random.split(jax.random.key(0), n)
    start = TabularEnvState(state=jnp.asarray(2, jnp.int32), time=jnp.asarray(0, jnp.int32))
    step = jax.jit(jax.vmap(lambda k: env.step(k, start, jnp.asarray(1), env.default_params)))
    obs, state, reward, terminated, truncated, info = step(keys)
    counts = np.bincount(np.asarray(obs), minlength=5)
    assert chi2_stat(counts, m.P[2, 1]) < CHI2_CRIT[4]
    np.testing.assert_allclose(reward, np.asarray(m.R)[2, 1, np.asarray(obs)], rtol=1e-6)
    assert np.all(state.time == 1) and not terminated.any() and not truncated.any()
    assert info == {}

    obs0, _ = jax.jit(jax.vmap(lambda k: env.reset(k, env.default_params)))(keys)
    counts = np.bincount(np.asarray(obs0), minlength=5)
    assert counts[4] == 0
    assert chi2_stat(counts[:4], m.init[:4]) < CHI2_CRIT[3]


def test_tabular_env_truncates_at_time_limit():
    # 0 -> 1 -> 2 -> 3 (terminal) deterministically; 4 loops forever.
    P = np.zeros((5, 1, 5))
    P[[0, 1, 2, 3, 4], 0, [1, 2, 3, 3, 4]] = 1.0
    m = make_mdp(P, np.ones((5, 1)), 1.0, terminal=[False, False, False, True, False])

    def run(env, s0, n):
        s = TabularEnvState(state=jnp.asarray(s0, jnp.int32), time=jnp.asarray(0, jnp.int32))
        out = []
        for _ in range(n):
            _, s, _, term, trunc, _ = env.step(jax.random.key(0), s, jnp.asarray(0))
            out.append((bool(term), bool(trunc)))
        return out

    f, t = False, True
    assert run(TabularEnv(m, max_steps_in_episode=3), 4, 3) == [(f, f), (f, f), (f, t)]
    # reaching a terminal state exactly at the limit is termination, not truncation
    assert run(TabularEnv(m, max_steps_in_episode=3), 0, 3) == [(f, f), (f, f), (t, f)]
    assert run(TabularEnv(m, max_steps_in_episode=10), 4, 2) == [(f, f), (f, f)]


def test_tabular_env_vmaps_over_a_batch_of_mdps():
    mdps = [make_mdp(*random_dense(seed), 0.9) for seed in range(3)]
    env = TabularEnv(mdps[0], max_steps_in_episode=7)
    params = env.params_for(stack(mdps))
    assert params.max_steps_in_episode.shape == (3,)

    def rollout(key, params):
        k0, k1 = jax.random.split(key)
        obs, s = env.reset(k0, params)
        obs2, s, r, *_ = env.step(k1, s, jnp.asarray(1), params)
        return obs, obs2, r

    key = jax.random.key(2)
    batched = jax.jit(jax.vmap(rollout, in_axes=(None, 0)))(key, params)
    single_fn = jax.jit(rollout)
    for i, m in enumerate(mdps):
        single = single_fn(key, env.params_for(m))
        for b, o in zip(batched, single, strict=True):
            np.testing.assert_array_equal(b[i], o)


# ----------------------------------------------------------------------------- Garnet


def test_garnet_rows_and_branching():
    m = garnet(jax.random.key(0), *GARNET, gamma=0.8)
    P = np.asarray(m.P)
    np.testing.assert_allclose(P.sum(-1), 1.0, atol=1e-6)
    np.testing.assert_array_equal((P > 0).sum(-1), GARNET[2])
    R = np.asarray(m.R)
    assert ((R >= 0) & (R < 1)).all() and (R[P == 0] == 0).all()
    r = m.expected_reward()  # one reward per pair
    np.testing.assert_allclose(R.max(-1), r, rtol=1e-6)
    assert float(m.gamma) == pytest.approx(0.8) and not m.terminal.any()
    make_mdp(m.P, m.R, m.gamma, init=m.init)  # passes validation


def test_garnet_vmaps_over_keys_and_matches_sparse():
    keys = jax.random.split(jax.random.key(3), 4)
    batch = jax.vmap(lambda k: garnet(k, *GARNET))(keys)
    assert batch.P.shape == (4, 8, 2, 8)  # GARNET sizes
    for i in (0, 3):
        single = garnet(keys[i], *GARNET)
        np.testing.assert_allclose(batch.P[i], single.P, atol=1e-7)
        np.testing.assert_allclose(batch.R[i], single.R, atol=1e-7)
        dense = jax.jit(to_dense)(garnet_sparse(keys[i], *GARNET))
        np.testing.assert_allclose(dense.P, single.P, atol=1e-7)
    assert not np.allclose(batch.P[0], batch.P[1])
    # gamma may be traced (sweeps vmap over it): tracing must not trip the validation
    out = jax.eval_shape(jax.vmap(lambda g: garnet(keys[0], *GARNET, gamma=g)), jnp.ones(5))
    assert out.gamma.shape == (5,) and out.P.shape == (5, 8, 2, 8)


def test_garnet_sparse_distinct_uniform_successors():
    S, A, b = GARNET
    for seed in range(4):
        sp = garnet_sparse(jax.random.key(seed), *GARNET)
        assert isinstance(sp, SparseMDP) and sp.next_states.shape == (S, A, b)
        ns = np.sort(np.asarray(sp.next_states), -1)
        assert (np.diff(ns, axis=-1) > 0).all() and ns.min() >= 0 and ns.max() < S
        assert (np.asarray(sp.probs) > 0).all()
        np.testing.assert_allclose(np.asarray(sp.probs).sum(-1), 1.0, atol=1e-6)
    # Floyd's algorithm gives exactly uniform 2-subsets of 5 states: 10 equally likely pairs
    small = np.sort(np.asarray(garnet_sparse(jax.random.key(5), 5, 2000, 2).next_states), -1)
    pair_id = small[..., 0] * 5 + small[..., 1]
    counts = np.bincount(pair_id.ravel(), minlength=25)[
        [i * 5 + j for i in range(5) for j in range(i + 1, 5)]
    ]
    assert counts.sum() == 5 * 2000
    assert chi2_stat(counts, np.full(10, 0.1)) < CHI2_CRIT[9]


@pytest.mark.parametrize(
    "args, match",
    [
        ((0, 2, 1), "num_states"),
        ((4, 2.0, 1), "num_actions"),
        ((4, 2, 5), "branching"),
        ((4, 2, 0), "branching"),
    ],  # fmt: skip
)
def test_garnet_rejects_bad_sizes(args, match):
    with pytest.raises(ValueError, match=match):
        garnet(jax.random.key(0), *args)
    with pytest.raises(ValueError, match="gamma"):
        garnet_sparse(jax.random.key(0), 4, 2, 1, gamma=1.5)


def test_garnet_from_seed_is_deterministic():
    a, b = garnet_from_seed(7, *GARNET), garnet_from_seed(7, *GARNET)
    np.testing.assert_array_equal(a.P, b.P)
    np.testing.assert_array_equal(a.P, garnet(jax.random.key(7), *GARNET).P)
    assert not np.array_equal(a.P, garnet_from_seed(8, *GARNET).P)


# ----------------------------------------------------------------------------- Gymnasium

GYM_CASES = [
    ("FrozenLake-v1", dict(map_name="4x4", is_slippery=True)),
    ("FrozenLake-v1", dict(map_name="4x4", is_slippery=False)),
    ("FrozenLake-v1", dict(map_name="8x8", is_slippery=True)),
    ("FrozenLake-v1", dict(map_name="8x8", is_slippery=False)),
    ("CliffWalking-v1", dict(is_slippery=False)),
    ("CliffWalking-v1", dict(is_slippery=True)),
]


def ours(env_id, kw):
    return frozen_lake(**kw, gamma=1.0) if env_id.startswith("Frozen") else cliff_walking(**kw)


@needs_gym
@pytest.mark.parametrize("env_id, kw", GYM_CASES)
def test_toy_text_models_equal_gymnasium(env_id, kw):
    mine = ours(env_id, kw)
    theirs = from_gymnasium(gym.make(env_id, **kw), gamma=1.0)
    for field in ("P", "R", "gamma", "terminal", "init"):
        np.testing.assert_array_equal(getattr(mine, field), getattr(theirs, field), err_msg=field)
    if env_id.startswith("Cliff"):
        assert np.flatnonzero(mine.terminal).tolist() == [47]
        assert np.flatnonzero(mine.init).tolist() == [36]


@needs_gym
@pytest.mark.parametrize("env_id, kw", [c for c in GYM_CASES if not c[1]["is_slippery"]])
def test_tabular_env_steps_like_gymnasium(env_id, kw):
    reference = gym.make(env_id, **kw).unwrapped
    env = TabularEnv(ours(env_id, kw))
    step = jax.jit(env.step)
    rng = np.random.default_rng(0)
    obs_g, _ = reference.reset(seed=0)
    obs, state = env.reset(jax.random.key(0))
    assert int(obs) == obs_g
    key = jax.random.key(1)
    for a in rng.integers(0, 4, size=300):
        obs_g, r_g, term_g, trunc_g, _ = reference.step(int(a))
        obs, state, r, term, trunc, _ = step(key, state, jnp.asarray(a))
        assert (int(obs), float(r), bool(term)) == (obs_g, float(r_g), term_g)
        assert not bool(trunc) and not trunc_g
        if term_g:
            obs_g, _ = reference.reset()
            obs, state = env.reset(key)
            assert int(obs) == obs_g


class _FakeEnv:
    """Minimal toy-text-like env: 3 states, state 2 entered with and without termination."""

    class _Space:
        def __init__(self, n):
            self.n = n

    def __init__(self, consistent: bool):
        self.observation_space, self.action_space = self._Space(3), self._Space(1)
        self.P = {0: {0: [(1.0, 2, 1.0, True)]}, 1: {0: [(1.0, 2, 0.0, consistent)]},
                  2: {0: [(1.0, 0, 5.0, False)]}}  # fmt: skip


@needs_gym
def test_from_gymnasium_rejects_envs_without_a_model():
    with pytest.raises(ValueError, match="no explicit model"):
        from_gymnasium(gym.make("CartPole-v1"))


def test_from_gymnasium_errors_and_conventions():
    with pytest.raises(ValueError, match="no explicit model"):
        from_gymnasium(object())
    # state 2 entered with and without termination: terminated outcomes go to a sink (3)
    sink = from_gymnasium(_FakeEnv(consistent=False), gamma=0.5)
    np.testing.assert_array_equal(sink.terminal, [False, False, False, True])
    np.testing.assert_array_equal(sink.P[0, 0], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(sink.R[0, 0], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(sink.P[1, 0], [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(sink.P[2, 0], [1.0, 0.0, 0.0, 0.0])  # kept, not absorbing
    np.testing.assert_allclose(sink.init, [1 / 3, 1 / 3, 1 / 3, 0.0], rtol=1e-6)
    m = from_gymnasium(_FakeEnv(consistent=True), gamma=0.5)
    np.testing.assert_array_equal(m.terminal, [False, False, True])
    np.testing.assert_array_equal(m.P[2, 0], [0.0, 0.0, 1.0])  # made absorbing
    np.testing.assert_array_equal(m.R[0, 0], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(m.init, [0.5, 0.5, 0.0])
