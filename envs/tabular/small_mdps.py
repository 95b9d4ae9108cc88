"""Small textbook MDPs that are not gridworlds, each a validated :class:`TabularMDP`."""

from __future__ import annotations

from statistics import NormalDist

import numpy as np

from envs.tabular.mdp import TabularMDP, make_mdp


def _absorbing(P: np.ndarray, terminal: np.ndarray) -> np.ndarray:
    """``P [S, A, S]`` with self-loops for terminal states (their rows are left empty here)."""
    S = P.shape[0]
    P[terminal] = np.eye(S)[terminal][:, None, :]
    return P


def markov_chain(P, r, gamma: float, terminal=None, init=None) -> TabularMDP:
    """A Markov reward process as an MDP with a single action.

    Args:
      P: ``[S, S]`` transition matrix (rows sum to 1).
      r: ``[S]`` reward for leaving each state, or ``[S, S]`` reward of each transition.
      gamma: discount; ``terminal``, ``init`` as in :func:`~envs.tabular.make_mdp`.
    """
    P = np.asarray(P, np.float64)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"markov_chain: P must have shape [S, S], got {P.shape}")
    r = np.asarray(r, np.float64)
    if r.shape == P.shape:
        r = r[:, None, :]
    elif r.shape != (P.shape[0],):
        raise ValueError(f"markov_chain: r must have shape [S] or [S, S], got {r.shape}")
    return make_mdp(P[:, None, :], r, gamma, terminal=terminal, init=init)


def random_walk(n: int = 5, right_reward: float = 1.0, left_reward: float = 0.0) -> TabularMDP:
    """Random walk: Sutton & Barto (2018) Example 6.2, p. 125 (19 states: Example 7.1, p. 144).

    States ``0`` (left end, terminal), ``1..n`` (A..E for ``n = 5``), ``n + 1`` (right end,
    terminal). One action (a Markov reward process): left or right with probability 1/2.
    Reward ``right_reward`` (+1) on reaching the right end, ``left_reward`` (0; the 19-state
    walk of Example 7.1 uses -1) on the left end, 0 otherwise. Start in the centre state
    ``(n + 1) // 2`` (C). Gamma 1. True values ``v(i) = i / (n + 1)`` with the defaults.
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"random_walk: n must be a positive int, got {n!r}")
    S = n + 2
    P = np.zeros((S, S))
    R = np.zeros((S, S))
    for s in range(1, n + 1):
        P[s, s - 1] = P[s, s + 1] = 0.5
    R[1, 0] = left_reward
    R[n, n + 1] = right_reward
    terminal = np.zeros(S, bool)
    terminal[[0, n + 1]] = True
    P[terminal, terminal] = 1.0
    init = np.eye(S)[(n + 1) // 2]
    return markov_chain(P, R, 1.0, terminal=terminal, init=init)


def chain(
    n: int = 5, slip: float = 0.2, small: float = 2.0, large: float = 10.0, gamma: float = 0.99
) -> TabularMDP:
    """The n-chain of Strens (2000), "A Bayesian framework for RL", ICML, Fig. 1 (gym's NChain).

    States ``0..n-1`` in a line, start 0, no terminal (continuing). Action 0 ("forward")
    moves one state right with reward 0, or stays in the last state with reward ``large``
    (10); action 1 ("backward") returns to state 0 with reward ``small`` (2). With
    probability ``slip`` (0.2) the other action is performed. Greedy agents settle for the
    small reward; with gamma 0.99 the optimal policy is always forward.
    """
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"chain: n must be an int >= 2, got {n!r}")
    if not 0.0 <= float(slip) <= 1.0:
        raise ValueError(f"chain: slip must be in [0, 1], got {slip!r}")
    P = np.zeros((n, 2, n))
    R = np.zeros((n, 2, n))
    for s in range(n):
        fwd = min(s + 1, n - 1)
        fwd_r = large if s == n - 1 else 0.0
        for a, p_fwd in ((0, 1.0 - slip), (1, slip)):
            P[s, a, fwd] += p_fwd
            P[s, a, 0] += 1.0 - p_fwd
        R[s, :, fwd] = fwd_r  # fwd != 0 since n >= 2
        R[s, :, 0] = small
    init = np.eye(n)[0]
    return make_mdp(P, R, gamma, init=init)


def gamblers_problem(goal: int = 100, p_heads: float = 0.4) -> TabularMDP:
    """Gambler's problem: Sutton & Barto (2018) Example 4.3, p. 84 (Fig. 4.3).

    States ``0..goal`` (capital); 0 and ``goal`` terminal. Action ``a`` in ``0..goal // 2``
    stakes ``min(a, s, goal - s)`` — stakes above the legal maximum act like the maximum
    stake, so they never beat it (and ``argmax`` picks the legal, lower index on ties). The
    stake is won with probability ``p_heads``. Reward +1 on reaching ``goal``, else 0;
    gamma 1; ``init`` uniform over ``1..goal-1``. Stake 0 is a zero-reward self-loop, which
    ties with the optimum when gamma = 1: take ``argmax`` over actions ``1..`` to get the
    book's policy.
    """
    if not isinstance(goal, int) or goal < 2:
        raise ValueError(f"gamblers_problem: goal must be an int >= 2, got {goal!r}")
    if not 0.0 <= float(p_heads) <= 1.0:
        raise ValueError(f"gamblers_problem: p_heads must be in [0, 1], got {p_heads!r}")
    S, A = goal + 1, goal // 2 + 1
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    for s in range(1, goal):
        for a in range(A):
            stake = min(a, s, goal - s)
            P[s, a, s + stake] += p_heads
            P[s, a, s - stake] += 1.0 - p_heads
        R[s, :, goal] = 1.0
    terminal = np.zeros(S, bool)
    terminal[[0, goal]] = True
    return make_mdp(_absorbing(P, terminal), R, 1.0, terminal=terminal)


SIX_STATE_EDGES = {
    0: ((1, 1.0), (2, 2.0)),
    1: ((3, 1.0), (4, 1.0)),
    2: ((4, -1000.0),),
    3: ((5, 1.0),),
    4: ((5, 10.0),),
}


def six_state_decision() -> TabularMDP:
    """A six-state deterministic decision graph (a lecture example).

    Edges ``0->1 (+1), 0->2 (+2), 1->3 (+1), 1->4 (+1), 2->4 (-1000), 3->5 (+1), 4->5 (+10)``;
    state 5 terminal; start 0; gamma 1. Two actions: action ``i`` follows the ``i``-th edge
    (states with one edge take it with either action). The three paths return 3, 12 and -988:
    the greedy first step (+2) is the worst choice.
    """
    S, A = 6, 2
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    for s, edges in SIX_STATE_EDGES.items():
        for a in range(A):
            s2, r = edges[min(a, len(edges) - 1)]
            P[s, a, s2] = 1.0
            R[s, a, s2] = r
    terminal = np.eye(S, dtype=bool)[5]
    return make_mdp(_absorbing(P, terminal), R, 1.0, terminal=terminal, init=np.eye(S)[0])


def _normal_atoms(mean: float, std: float, m: int) -> np.ndarray:
    """``m`` equally likely values with exactly the given mean and std (midpoint quantiles)."""
    if m == 1:
        return np.array([mean])
    z = np.array([NormalDist().inv_cdf((i + 0.5) / m) for i in range(m)])
    z = (z - z.mean()) / z.std()
    return mean + std * z


def maximization_bias(
    num_b_actions: int = 10,
    mean: float = -0.1,
    std: float = 1.0,
    num_reward_atoms: int = 8,
) -> TabularMDP:
    """Maximization bias: Sutton & Barto (2018) Example 6.7, p. 135 (Fig. 6.5).

    States: ``0`` = A (start), ``1`` = B, ``2`` = right end (terminal), ``3..3+m-1`` = left
    ends ``T_1..T_m`` (terminal). Actions ``0`` = left, ``1`` = right (as in the figure):
    from A, left -> B and right -> terminal, both with reward 0. Every action of B goes to one
    of the ``T_i`` with probability ``1/m``, with reward ``atom_i``: the ``m``
    (``num_reward_atoms``) atoms discretise N(mean, std^2) = N(-0.1, 1) by midpoint quantiles,
    rescaled so their mean is exactly -0.1 and std exactly 1. A tabular MDP stores one reward
    per ``(s, a, s')``, so this is how :class:`~envs.tabular.TabularEnv` samples *noisy* B
    rewards (with one terminal they would be a deterministic -0.1 and the bias would vanish);
    ``num_reward_atoms=1`` gives that deterministic variant.

    Every state has ``max(2, num_b_actions)`` actions; A's actions ``>= 2`` are copies of
    right (no noise, so no extra bias; but epsilon-greedy then explores left with
    ``eps / num_actions``): :func:`maximization_bias_action_mask` gives the legal actions.
    """
    if not isinstance(num_b_actions, int) or num_b_actions < 1:
        raise ValueError(
            f"maximization_bias: num_b_actions must be a positive int, got {num_b_actions!r}"
        )
    if not isinstance(num_reward_atoms, int) or num_reward_atoms < 1:
        raise ValueError(
            f"maximization_bias: num_reward_atoms must be a positive int, got {num_reward_atoms!r}"
        )
    m = num_reward_atoms
    S, A = 3 + m, max(2, num_b_actions)
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    P[0, 0, 1] = 1.0
    P[0, 1:, 2] = 1.0
    P[1, :, 3:] = 1.0 / m
    R[1, :, 3:] = _normal_atoms(mean, std, m)
    terminal = np.arange(S) >= 2
    return make_mdp(_absorbing(P, terminal), R, 1.0, terminal=terminal, init=np.eye(S)[0])


def maximization_bias_action_mask(num_b_actions: int = 10, num_reward_atoms: int = 8) -> np.ndarray:
    """``[S, A]`` bool: the book's legal actions (A: left/right; B: all; terminals: all)."""
    S, A = 3 + num_reward_atoms, max(2, num_b_actions)
    mask = np.ones((S, A), bool)
    mask[0, 2:] = False
    mask[1, num_b_actions:] = False
    return mask


__all__ = [
    "chain",
    "gamblers_problem",
    "markov_chain",
    "maximization_bias",
    "maximization_bias_action_mask",
    "random_walk",
    "six_state_decision",
]
