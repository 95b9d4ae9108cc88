"""Textbook problems: the gridworld builder by hand, published values by NumPy solves
(not jaxrl.dp), and every tabular registry name through ``envs.make``."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.registry import _REGISTRY
from envs.tabular import (
    GRID_PROBLEMS,
    TabularEnv,
    TabularEnvState,
    TabularMDP,
    chain,
    cliff_walking,
    frozen_lake,
    frozen_lake_8x8,
    gamblers_problem,
    grid_info,
    gridworld,
    gridworld_with_info,
    lecture_gridworld,
    markov_chain,
    maximization_bias,
    maximization_bias_action_mask,
    problem_grid_info,
    random_walk,
    russell_norvig_4x3,
    six_state_decision,
    sutton_barto_4x4,
    sutton_barto_5x5,
    windy_gridworld,
)


def np_model(m: TabularMDP):
    return (
        np.asarray(m.P, np.float64),
        np.asarray(m.R, np.float64),
        float(m.gamma),
        np.asarray(m.terminal),
    )


def value_iteration(m: TabularMDP, tol: float = 1e-11, max_iters: int = 100_000) -> np.ndarray:
    P, R, g, _ = np_model(m)
    v = np.zeros(P.shape[0])
    for _ in range(max_iters):
        v_new = np.einsum("sat,sat->sa", P, R + g * v).max(1)
        if np.abs(v_new - v).max() < tol:
            return v_new
        v = v_new
    raise AssertionError("value iteration did not converge")


def evaluate(m: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """Exact v_pi for ``policy [S, A]`` by a linear solve on the non-terminal states."""
    P, R, g, term = np_model(m)
    P_pi = np.einsum("sa,sat->st", policy, P)
    r_pi = np.einsum("sa,sat,sat->s", policy, P, R)
    live = ~term
    v = np.zeros(len(r_pi))
    v[live] = np.linalg.solve(np.eye(live.sum()) - g * P_pi[np.ix_(live, live)], r_pi[live])
    return v


def uniform(m: TabularMDP) -> np.ndarray:
    return np.full((m.num_states, m.num_actions), 1.0 / m.num_actions)


# ----------------------------------------------------------------------------- builder

TINY = ("S.#", "..G")  # states: (0,0)=0 (0,1)=1 (1,0)=2 (1,1)=3 (1,2)=4; wall at (0,2)


def test_gridworld_by_hand():
    m, info = gridworld_with_info(
        TINY,
        terminal="G",
        rewards={"G": 10.0},
        step_reward=-1.0,
        bump_reward=-5.0,
        slip=0.2,
        gamma=0.9,
    )
    P, R, g, term = np_model(m)
    assert P.shape == (5, 4, 5) and g == pytest.approx(0.9)
    right, up = 1, 0
    # state 1 = (0, 1), right: 0.8 into the wall (stay, bump), 0.1 down to 3, 0.1 up off-grid
    np.testing.assert_allclose(P[1, right], [0, 0.9, 0, 0.1, 0], atol=1e-7)
    assert R[1, right, 1] == pytest.approx(-6.0) and R[1, right, 3] == pytest.approx(-1.0)
    # state 3 = (1, 1), right: 0.8 to the goal (-1 + 10), 0.1 up to 1, 0.1 down off-grid
    np.testing.assert_allclose(P[3, right], [0, 0.1, 0, 0.1, 0.8], atol=1e-7)
    np.testing.assert_allclose(R[3, right, [1, 3, 4]], [-1.0, -6.0, 9.0], rtol=1e-6)
    # state 0 = (0, 0), up: 0.8 off-grid, 0.1 left off-grid (both stay), 0.1 right to 1
    np.testing.assert_allclose(P[0, up], [0.9, 0.1, 0, 0, 0], atol=1e-7)
    np.testing.assert_array_equal(term, [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(P[4, :, 4], 1.0)
    np.testing.assert_array_equal(m.init, [1, 0, 0, 0, 0])
    # GridInfo
    assert info.shape == (2, 3) and info.action_names == ("up", "right", "down", "left")
    np.testing.assert_array_equal(info.cells, [[0, 0], [0, 1], [1, 0], [1, 1], [1, 2]])
    np.testing.assert_array_equal(info.state_index, [[0, 1, -1], [2, 3, 4]])
    grid = info.to_grid(np.arange(5.0))
    assert np.isnan(grid[0, 2]) and grid[1, 2] == 4.0
    np.testing.assert_array_equal(info.cells_with("G"), [4])
    assert grid_info("\n  S.#\n  ..G\n").layout == TINY  # dedented multi-line string


def test_gridworld_teleports_pits_and_wind():
    m5 = sutton_barto_5x5()
    P, R, _, _ = np_model(m5)
    np.testing.assert_array_equal(P[1, :, 21], 1.0)  # A=(0,1) -> A'=(4,1)
    np.testing.assert_array_equal(R[1, :, 21], 10.0)
    np.testing.assert_array_equal(P[3, :, 13], 1.0)  # B=(0,3) -> B'=(2,3)
    np.testing.assert_array_equal(R[3, :, 13], 5.0)
    assert P[0, 0, 0] == 1.0 and R[0, 0, 0] == -1.0  # off the grid: stay, -1
    assert P[0, 1, 1] == 1.0 and R[0, 1, 1] == 0.0
    assert not m5.terminal.any() and np.allclose(m5.init, 1 / 25)

    P, R, _, _ = np_model(cliff_walking())
    up, right, down = 0, 1, 2
    assert P[36, right, 36] == 1.0 and R[36, right, 36] == -100.0  # into the cliff
    assert P[24, down, 36] == 1.0 and R[24, down, 36] == -1.0
    assert P[35, down, 47] == 1.0 and R[35, down, 47] == -1.0  # the goal
    assert P[36, up, 24] == 1.0

    P, _, _, _ = np_model(windy_gridworld())
    assert P[33, right, 24] == 1.0  # column 3 has wind 1
    assert P[6, up, 6] == 1.0  # wind 2 at the top row: clipped
    assert P[31, right, 32] == 1.0  # no wind in column 1
    P, _, _, _ = np_model(windy_gridworld(stochastic=True))
    np.testing.assert_allclose(P[33, right, [34, 24, 14]], 1 / 3, rtol=1e-6)  # w - 1, w, w + 1
    np.testing.assert_allclose(P[36, right, [27, 17, 7]], 1 / 3, rtol=1e-6)  # wind 2
    assert P[31, right, 32] == 1.0  # calm columns stay deterministic
    np.testing.assert_allclose(P.sum(-1), 1.0, atol=1e-6)


BAD_GRIDS = [
    (dict(layout=("S..", "..")), "equal length"),
    (dict(layout=()), "empty"),
    (dict(layout=("###",)), "no free cell"),
    (dict(layout=("S. .",)), "whitespace"),
    (dict(layout=TINY, terminal="X"), "'X' does not appear"),
    (dict(layout=TINY, rewards={"Q": 1.0}), "'Q' does not appear"),
    (dict(layout=TINY, slip=1.5), "slip must be in"),
    (dict(layout=TINY, wind=[1, 2]), "one value per column"),
    (dict(layout=TINY, actions=("up", "jump")), "unknown actions"),
    (dict(layout=TINY, actions="up"), "sequence of names"),
    (
        dict(layout=("S..", "..."), teleports={".": ("S", 1.0)}, pits={"S": (".", 0.0)}),
        "exactly one cell",
    ),
    (dict(layout=TINY, teleports={"S": "G"}), r"\(dest_char, reward\)"),
    (dict(layout=TINY, gamma=1.5), "gamma"),
]


@pytest.mark.parametrize("kwargs, match", BAD_GRIDS)
def test_gridworld_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gridworld(**kwargs)


def test_problem_grid_info_matches_every_grid_problem():
    for name in GRID_PROBLEMS:
        info = problem_grid_info(name)
        m = envs.make(name)[0].model if name in _REGISTRY else getattr(envs.tabular, name)()
        assert len(info.cells) == m.num_states and len(info.action_names) == m.num_actions
    assert problem_grid_info("russell_norvig_4x3").to_grid(np.arange(11.0))[1, 2] == 5.0
    assert problem_grid_info("frozen_lake", map_name="8x8").shape == (8, 8)
    assert problem_grid_info("windy_gridworld", king_moves=True).action_names[4] == "up_right"
    with pytest.raises(ValueError, match="not a gridworld"):
        problem_grid_info("gamblers_problem")


# ----------------------------------------------------------------------------- textbook values


def test_sutton_barto_4x4_random_policy_values():  # Figure 4.1
    m = sutton_barto_4x4()
    expected = [0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20, -14, 0]
    np.testing.assert_allclose(evaluate(m, uniform(m)), expected, atol=1e-6)


def test_sutton_barto_5x5_values():  # Figures 3.2 and 3.5
    m = sutton_barto_5x5()
    np.testing.assert_array_equal(
        np.round(evaluate(m, uniform(m))[:5], 1), [3.3, 8.8, 4.4, 5.3, 1.5]
    )
    v_star = value_iteration(m)
    np.testing.assert_array_equal(np.round(v_star[:5], 1), [22.0, 24.4, 22.0, 19.4, 17.5])


def test_russell_norvig_4x3_optimal_values():  # AIMA Figure 17.3
    v = value_iteration(russell_norvig_4x3())
    grid = problem_grid_info("russell_norvig_4x3").to_grid(v)
    expected = [
        [0.812, 0.868, 0.918, 0.0],
        [0.762, np.nan, 0.660, 0.0],
        [0.705, 0.655, 0.611, 0.388],
    ]
    np.testing.assert_array_equal(np.round(grid, 3), expected)
    # living reward is paid on every move, terminal rewards come on top
    # (states: top row 0..3, middle 4, 5, 6, bottom 7..10)
    P, R, _, _ = np_model(russell_norvig_4x3())
    right = 1
    assert P[2, right, 3] == pytest.approx(0.8) and R[2, right, 3] == pytest.approx(0.96)
    assert P[2, right, 5] == pytest.approx(0.1) and R[2, right, 5] == pytest.approx(-0.04)
    assert P[5, right, 6] == pytest.approx(0.8) and R[5, right, 6] == pytest.approx(-1.04)
    assert P[4, right, 4] == pytest.approx(0.8)  # the wall at (1, 1): stay


def test_random_walk_true_values():  # Example 6.2 and Example 7.1
    m = random_walk()
    assert m.num_states == 7 and m.num_actions == 1
    np.testing.assert_array_equal(np.flatnonzero(m.terminal), [0, 6])
    np.testing.assert_array_equal(np.flatnonzero(m.init), [3])
    v = evaluate(m, np.ones((7, 1)))
    np.testing.assert_allclose(v[1:6], np.arange(1, 6) / 6, atol=1e-6)
    v19 = evaluate(random_walk(19, left_reward=-1.0), np.ones((21, 1)))
    np.testing.assert_allclose(v19[1:20], (np.arange(1, 20) - 10) / 10, atol=1e-5)


def test_six_state_policy_returns():
    m = six_state_decision()
    P, R, _, _ = np_model(m)
    edges = {
        (s, int(t)): R[s, a, t]
        for s in range(6)
        for a in range(2)
        for t in np.flatnonzero(P[s, a])
        if s != 5
    }
    assert edges == {
        (0, 1): 1,
        (0, 2): 2,
        (1, 3): 1,
        (1, 4): 1,
        (2, 4): -1000,
        (3, 5): 1,
        (4, 5): 10,
    }
    returns = set()
    for a0, a1 in itertools.product(range(2), repeat=2):
        policy = np.zeros((6, 2))
        policy[:, 0] = 1.0
        policy[0], policy[1] = np.eye(2)[a0], np.eye(2)[a1]
        returns.add(round(float(evaluate(m, policy)[0]), 6))
    assert returns == {3.0, 12.0, -988.0}
    assert value_iteration(m)[0] == pytest.approx(12.0)


def test_gamblers_problem_optimal_values():  # Figure 4.3
    m = gamblers_problem()
    assert m.num_states == 101 and m.num_actions == 51
    v = value_iteration(m)
    assert v[0] == 0 and v[100] == 0  # terminal; reaching 100 pays +1 on the way in
    assert (np.diff(v[1:100]) > 0).all()  # strictly increasing in capital
    # with p < 1/2 bold play is optimal: v(25) = p^2, v(50) = p, v(75) = p + (1 - p) p
    np.testing.assert_allclose(v[[25, 50, 75]], [0.16, 0.4, 0.64], atol=1e-6)
    P, R, _, _ = np_model(m)
    np.testing.assert_array_equal(P[10, 50], P[10, 10])  # illegal stakes act as the max stake
    assert P[10, 0, 10] == 1.0  # stake 0: self-loop
    assert R[90, 10, 100] == 1.0 and P[90, 10, 100] == pytest.approx(0.4)


def test_windy_gridworld_shortest_paths():  # Example 6.5, Exercise 6.9
    assert value_iteration(windy_gridworld())[30] == pytest.approx(-15.0)
    assert value_iteration(windy_gridworld(king_moves=True))[30] == pytest.approx(-7.0)
    assert windy_gridworld(king_moves=True, stay_action=True).num_actions == 9
    assert np.flatnonzero(windy_gridworld().terminal).tolist() == [37]


def test_cliff_and_lecture_optimal_values():
    assert value_iteration(cliff_walking())[36] == pytest.approx(-13.0)  # the edge path
    m = lecture_gridworld()
    P, R, g, _ = np_model(m)
    assert R[2, 1, 3] == pytest.approx(1.0) and R[7, 0, 3] == pytest.approx(1.0)
    assert R[12, 0, 8] == pytest.approx(-0.01) and R[12, 3, 12] == pytest.approx(-0.01)
    # 6 moves from (3, 0) to (0, 3): five at -0.01, then +1
    expected = -0.01 * sum(g**k for k in range(5)) + g**5
    assert value_iteration(m)[12] == pytest.approx(expected, rel=1e-6)


def test_chain_dynamics_and_optimal_policy():  # Strens (2000)
    P, R, _, _ = np_model(chain())
    np.testing.assert_allclose(P[1, 0], [0.2, 0, 0.8, 0, 0], atol=1e-7)
    np.testing.assert_allclose(P[4, 1], [0.8, 0, 0, 0, 0.2], atol=1e-7)
    assert R[4, 0, 4] == 10 and R[2, 1, 0] == 2 and R[2, 0, 3] == 0
    for gamma, best in ((0.99, 0), (0.5, 1)):
        m = chain(gamma=gamma)
        v = value_iteration(m)
        P, R, g, _ = np_model(m)
        q = np.einsum("sat,sat->sa", P, R + g * v)
        assert q[0].argmax() == best  # far-sighted: forward; myopic: take the small reward


def test_maximization_bias_structure():  # Example 6.7
    m = maximization_bias()
    P, R, _, term = np_model(m)
    assert m.num_states == 11 and m.num_actions == 10
    assert P[0, 0, 1] == 1.0 and R[0, 0, 1] == 0.0  # left -> B
    np.testing.assert_array_equal(P[0, 1:, 2], 1.0)  # right (and copies) -> terminal
    atoms = R[1, 0, 3:]
    np.testing.assert_allclose(P[1, :, 3:], 1 / 8, rtol=1e-6)
    assert atoms.mean() == pytest.approx(-0.1, abs=1e-6) and atoms.std() == pytest.approx(1.0, 1e-5)
    np.testing.assert_array_equal(R[1, 3, 3:], atoms)
    np.testing.assert_array_equal(term, np.arange(11) >= 2)
    v = value_iteration(m)
    assert v[0] == pytest.approx(0.0) and v[1] == pytest.approx(-0.1, abs=1e-6)
    mask = maximization_bias_action_mask()
    assert mask[0].tolist() == [True, True] + [False] * 8 and mask[1].all()
    np.testing.assert_allclose(maximization_bias(num_reward_atoms=1).R[1, 0, 3], -0.1)
    assert maximization_bias(num_b_actions=1).num_actions == 2


def test_maximization_bias_env_samples_noisy_rewards():
    env = TabularEnv(maximization_bias())
    at_b = TabularEnvState(state=jnp.asarray(1, jnp.int32), time=jnp.asarray(0, jnp.int32))
    keys = jax.random.split(jax.random.key(0), 4000)
    _, _, r, term, _, _ = jax.jit(jax.vmap(lambda k: env.step(k, at_b, jnp.asarray(3))))(keys)
    r = np.asarray(r)
    assert term.all() and len(np.unique(r)) == 8
    assert abs(r.mean() + 0.1) < 0.08 and abs(r.std() - 1.0) < 0.05


def test_frozen_lake_variants_and_errors():
    np.testing.assert_array_equal(frozen_lake_8x8().P, frozen_lake(map_name="8x8").P)
    m = frozen_lake(desc=["SH", "FG"], is_slippery=False, reward_schedule=(5, -1, -0.1))
    P, R, _, term = np_model(m)
    left, down, right, up = 0, 1, 2, 3  # Gymnasium's order
    assert P[0, right, 1] == 1.0 and R[0, right, 1] == -1  # into the hole
    assert P[0, down, 2] == 1.0 and R[0, down, 2] == pytest.approx(-0.1)
    assert P[2, right, 3] == 1.0 and R[2, right, 3] == 5
    assert P[0, left, 0] == 1.0 and P[0, up, 0] == 1.0
    np.testing.assert_array_equal(term, [False, True, False, True])
    slip = np_model(frozen_lake(success_rate=0.5))[0]
    np.testing.assert_allclose(slip[0, down, [0, 4, 1]], [0.25, 0.5, 0.25])
    with pytest.raises(ValueError, match="map_name"):
        frozen_lake(map_name="5x5")
    with pytest.raises(ValueError, match="reward_schedule"):
        frozen_lake(reward_schedule=(1, 0))


def test_markov_chain():
    m = markov_chain([[0.5, 0.5], [0.0, 1.0]], [1.0, 0.0], 0.9, terminal=[False, True])
    assert m.num_actions == 1
    v = evaluate(m, np.ones((2, 1)))
    assert v[0] == pytest.approx(1.0 / (1.0 - 0.45))
    with pytest.raises(ValueError, match=r"\[S, S\]"):
        markov_chain(np.ones((2, 3)) / 3, [0.0, 0.0], 0.9)
    with pytest.raises(ValueError, match="r must have shape"):
        markov_chain(np.eye(2), [0.0, 0.0, 0.0], 0.9)
    with pytest.raises(ValueError, match="sum to 1"):
        markov_chain([[0.5, 0.4], [0.0, 1.0]], [0.0, 0.0], 0.9)


@pytest.mark.parametrize(
    "fn, kwargs, match",
    [
        (random_walk, dict(n=0), "n must be"),
        (chain, dict(n=1), "n must be"),
        (chain, dict(slip=2.0), "slip"),
        (gamblers_problem, dict(goal=1), "goal"),
        (gamblers_problem, dict(p_heads=1.2), "p_heads"),
        (maximization_bias, dict(num_b_actions=0), "num_b_actions"),
        (maximization_bias, dict(num_reward_atoms=0), "num_reward_atoms"),
        (russell_norvig_4x3, dict(slip=-0.1), "slip"),
    ],
)
def test_problems_reject_bad_arguments(fn, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fn(**kwargs)


# ----------------------------------------------------------------------------- registry

TABULAR_NAMES = sorted(
    n for n, t in _REGISTRY.items() if isinstance(t, str) and t.startswith("envs.tabular:")
)


def test_every_tabular_registry_name_builds():
    assert len(TABULAR_NAMES) >= 16
    for name in TABULAR_NAMES:
        # the garnet entry at the small test size (its default size compiles another program)
        kwargs = dict(num_states=8, num_actions=2, branching=3) if name == "garnet" else {}
        env, params = envs.make(name, **kwargs)
        assert isinstance(env, TabularEnv), name
        assert env.observation_space(params).n == env.num_states > 1
        assert env.action_space(params).n == env.num_actions >= 1
        np.testing.assert_allclose(np.asarray(params.model.probs).sum(-1), 1.0, atol=1e-5)
    env, params = envs.make("FrozenLake-v1", is_slippery=False, max_steps_in_episode=5)
    assert env.max_steps_in_episode == 5 and int(params.max_steps_in_episode) == 5
    assert env.model.num_successors == 1
