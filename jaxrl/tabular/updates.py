"""One-transition TD update rules, rlax-style (Sutton & Barto 2018, chapter 6).

Two layers, both pure and single-stream (callers ``vmap``):

* TD errors of one transition from rows of values (the same names and signatures as
  ``rlax``): :func:`td_learning`, :func:`sarsa`, :func:`q_learning`, :func:`expected_sarsa`,
  :func:`double_q_learning`;
* table updates ``table[s_tm1(, a_tm1)] += alpha * td_error`` that read the rows from the
  tables: :func:`td0_update`, :func:`sarsa_update`, :func:`q_learning_update`,
  :func:`expected_sarsa_update`, :func:`double_q_learning_update`, plus the end-of-episode
  constant-alpha Monte Carlo update :func:`mc_update`.

``discount_t`` is ``gamma * (1 - terminated_t)``: zero at a true terminal, ``gamma`` at a time
limit (truncation bootstraps from the value of the state reached).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# --- TD errors ------------------------------------------------------------------------------


def td_learning(v_tm1: jax.Array, r_t: jax.Array, discount_t: jax.Array, v_t: jax.Array):
    """TD(0) error ``r_t + discount_t v_t - v_tm1`` (eq. 6.2); all scalars."""
    return r_t + discount_t * v_t - v_tm1


def sarsa(q_tm1, a_tm1, r_t, discount_t, q_t, a_t):
    """SARSA error ``r_t + discount_t q_t[a_t] - q_tm1[a_tm1]`` (eq. 6.7); ``q_* [A]``."""
    return r_t + discount_t * q_t[a_t] - q_tm1[a_tm1]


def q_learning(q_tm1, a_tm1, r_t, discount_t, q_t):
    """Q-learning error ``r_t + discount_t max_a q_t[a] - q_tm1[a_tm1]`` (eq. 6.8)."""
    return r_t + discount_t * jnp.max(q_t) - q_tm1[a_tm1]


def expected_sarsa(q_tm1, a_tm1, r_t, discount_t, q_t, probs_a_t):
    """Expected SARSA error ``r_t + discount_t sum_a pi(a) q_t[a] - q_tm1[a_tm1]`` (eq. 6.9)."""
    return r_t + discount_t * jnp.sum(probs_a_t * q_t) - q_tm1[a_tm1]


def double_q_learning(q_tm1, a_tm1, r_t, discount_t, q_t_value, q_t_selector):
    """Double Q-learning error: the selector picks ``argmax``, the other table evaluates it.

    ``r_t + discount_t q_t_value[argmax q_t_selector] - q_tm1[a_tm1]`` (Sec. 6.7, van Hasselt
    2010); ties in the selector go to the lowest action index.
    """
    return r_t + discount_t * q_t_value[jnp.argmax(q_t_selector)] - q_tm1[a_tm1]


# --- table updates --------------------------------------------------------------------------


def _add_at(table, index, delta):
    """``table[index] += delta``, written as ``set(old + delta)``.

    The sum is then formed by ordinary element-wise code in both the single-stream and the
    ``vmap``-ed program (a scatter-add would add outside the fusion that computes ``delta``
    in one and inside it in the other, and XLA's fused multiply-adds round differently), so
    a seed in a batch gives bit-for-bit the result of the seed alone.
    """
    return table.at[index].set(table[index] + delta)


def td0_update(v, s_tm1, r_t, discount_t, s_t, alpha):
    """``v[s_tm1] += alpha (r_t + discount_t v[s_t] - v[s_tm1])`` on ``v [S]``."""
    return _add_at(v, (s_tm1,), alpha * td_learning(v[s_tm1], r_t, discount_t, v[s_t]))


def sarsa_update(q, s_tm1, a_tm1, r_t, discount_t, s_t, a_t, alpha):
    """SARSA step on ``q [S, A]``."""
    td = sarsa(q[s_tm1], a_tm1, r_t, discount_t, q[s_t], a_t)
    return _add_at(q, (s_tm1, a_tm1), alpha * td)


def _legal_row(q_row, legal):
    return q_row if legal is None else jnp.where(legal, q_row, -jnp.inf)


def q_learning_update(q, s_tm1, a_tm1, r_t, discount_t, s_t, alpha, legal_t=None):
    """Q-learning step on ``q [S, A]``; ``legal_t [A]`` (optional) restricts the max."""
    q_t = _legal_row(q[s_t], legal_t)
    return _add_at(q, (s_tm1, a_tm1), alpha * q_learning(q[s_tm1], a_tm1, r_t, discount_t, q_t))


def expected_sarsa_update(q, s_tm1, a_tm1, r_t, discount_t, s_t, probs_a_t, alpha):
    """Expected SARSA step on ``q [S, A]``; ``probs_a_t [A]`` is the policy at ``s_t``."""
    td = expected_sarsa(q[s_tm1], a_tm1, r_t, discount_t, q[s_t], probs_a_t)
    return _add_at(q, (s_tm1, a_tm1), alpha * td)


def double_q_learning_update(
    q1, q2, s_tm1, a_tm1, r_t, discount_t, s_t, alpha, update_first, legal_t=None
):
    """Double Q-learning step: with ``update_first`` (a fair coin) update ``q1`` with ``q2``'s
    value of ``argmax q1``, else the mirror image. ``legal_t [A]`` (optional) restricts the
    argmax. Returns ``(q1, q2)``."""
    sel1, sel2 = _legal_row(q1[s_t], legal_t), _legal_row(q2[s_t], legal_t)
    td1 = double_q_learning(q1[s_tm1], a_tm1, r_t, discount_t, q2[s_t], sel1)
    td2 = double_q_learning(q2[s_tm1], a_tm1, r_t, discount_t, q1[s_t], sel2)
    q1 = _add_at(q1, (s_tm1, a_tm1), jnp.where(update_first, alpha * td1, 0.0))
    q2 = _add_at(q2, (s_tm1, a_tm1), jnp.where(update_first, 0.0, alpha * td2))
    return q1, q2


def first_visits(states, mask, num_states: int):
    """``[T]`` bool: step ``t`` is in the episode (``mask``) and is ``states[t]``'s first visit."""
    T = states.shape[0]
    t_idx = jnp.arange(T)
    first_t = jnp.full((num_states,), T).at[states].min(jnp.where(mask, t_idx, T))
    return mask & (first_t[states] == t_idx)


def mc_update(v, n, states, returns, use, alpha_fn):
    """Constant-alpha Monte Carlo (eq. 6.1) at the end of an episode, on ``v [S]``.

    ``V(S_t) += alpha (G_t - V(S_t))`` for the steps ``t`` with ``use[t]``, in time order
    (every-visit: ``use`` = the episode's steps; first-visit: :func:`first_visits`).
    ``returns [T]`` come from :func:`jaxrl.returns.discounted_sum`; ``n [S]`` counts earlier updates of
    each state and ``alpha_fn(n_s) -> alpha`` gives the step size (constant or ``c / (c + n)``).
    Returns ``(v, n)``.
    """

    def body(carry, x):
        v, n = carry
        s, g, u = x
        delta = alpha_fn(n[s]) * (g - v[s])
        v = _add_at(v, (s,), jnp.where(u, delta, 0.0))
        n = n.at[s].add(u.astype(n.dtype))
        return (v, n), None

    (v, n), _ = jax.lax.scan(body, (v, n), (states, returns, use))
    return v, n


__all__ = [
    "double_q_learning",
    "double_q_learning_update",
    "expected_sarsa",
    "expected_sarsa_update",
    "first_visits",
    "mc_update",
    "q_learning",
    "q_learning_update",
    "sarsa",
    "sarsa_update",
    "td0_update",
    "td_learning",
]
