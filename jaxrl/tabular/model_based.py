"""Certainty-equivalence model-based control: a count-based model planned with :mod:`jaxrl.dp`.

The learner keeps visit counts ``N(s, a, s')``, reward sums and the set of states seen to
terminate. Its model is the maximum-likelihood MDP ``P(s'|s, a) = N(s, a, s') / N(s, a)``,
``r(s, a) = sum R / N(s, a)``. After every real step it backs up the pair just tried on the
model (:func:`backup_pair`, ``O(S)``); at the end of every episode (step mode: every update)
it plans on the whole estimate with ``planning_sweeps`` value-iteration sweeps
(:func:`jaxrl.dp.backup.q_from`), warm-started from the current ``q``. Pairs never tried keep
their initial value (``q_init``), so zero or optimistic initial values drive systematic
exploration when rewards are negative.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from envs.tabular import TabularMDP
from jaxrl.dp.backup import q_from


@flax.struct.dataclass
class CountModel:
    counts: jax.Array  # [S, A, S] transitions seen
    reward_sum: jax.Array  # [S, A] sum of rewards seen after (s, a)
    terminal: jax.Array  # [S] bool, states entered with terminated=True


def init_model(num_states: int, num_actions: int, dtype=jnp.float32) -> CountModel:
    return CountModel(
        counts=jnp.zeros((num_states, num_actions, num_states), dtype),
        reward_sum=jnp.zeros((num_states, num_actions), dtype),
        terminal=jnp.zeros((num_states,), bool),
    )


def update_model(
    model: CountModel, s_tm1, a_tm1, r_t, terminated_t, s_t, active=True
) -> CountModel:
    """Add one transition ``(s_tm1, a_tm1, r_t, s_t)`` to the counts (if ``active``)."""
    w = jnp.asarray(active, model.counts.dtype)
    return CountModel(
        counts=model.counts.at[s_tm1, a_tm1, s_t].add(w),
        reward_sum=model.reward_sum.at[s_tm1, a_tm1].add(w * r_t),
        terminal=model.terminal.at[s_t].set(model.terminal[s_t] | (terminated_t & active)),
    )


def estimated_mdp(model: CountModel, gamma: jax.Array) -> tuple[TabularMDP, jax.Array, jax.Array]:
    """The maximum-likelihood MDP, its expected rewards ``r [S, A]`` and ``visited [S, A]``.

    Unvisited rows of ``P`` are all zero (they are never backed up: see :func:`plan`). Only
    ``P``, ``gamma`` and ``terminal`` of the returned MDP are meaningful (``R`` is a
    placeholder; the expected reward ``r`` is returned separately).
    """
    n_sa = jnp.sum(model.counts, axis=-1)
    safe = jnp.maximum(n_sa, 1.0)
    P = model.counts / safe[..., None]
    r = model.reward_sum / safe
    S = n_sa.shape[0]
    mdp = TabularMDP(
        P=P,
        R=jnp.zeros((), P.dtype),
        gamma=jnp.asarray(gamma, P.dtype),
        terminal=model.terminal,
        init=jnp.full((S,), 1.0 / S, P.dtype),
    )
    return mdp, r, n_sa > 0


def _state_values(q: jax.Array, legal: jax.Array | None) -> jax.Array:
    return jnp.max(q if legal is None else jnp.where(legal, q, -jnp.inf), axis=-1)


def plan(
    model: CountModel, q: jax.Array, gamma: jax.Array, num_sweeps: int, legal=None
) -> jax.Array:
    """``num_sweeps`` value-iteration backups ``q <- r + gamma P max_a q`` on visited pairs.

    Warm-started from ``q``; unvisited pairs keep their values; terminal states count as 0;
    ``legal [S, A]`` (optional) restricts the max.
    """
    mdp, r, visited = estimated_mdp(model, gamma)

    def sweep(_, q):
        return jnp.where(visited, q_from(mdp, r, _state_values(q, legal)), q)

    return jax.lax.fori_loop(0, num_sweeps, sweep, q)


def backup_pair(model: CountModel, q: jax.Array, s, a, gamma, active=True, legal=None):
    """Back up one visited pair on the model: ``q[s, a] = r(s, a) + gamma E[max_a' q(s', a')]``.

    ``O(S)`` work: what the learner does after each real step between full plans.
    """
    counts = model.counts[s, a]  # [S]
    n = jnp.maximum(jnp.sum(counts), 1.0)
    v = jnp.where(model.terminal, 0.0, _state_values(q, legal))
    target = model.reward_sum[s, a] / n + gamma * jnp.dot(counts, v) / n
    return q.at[s, a].set(jnp.where(active, target, q[s, a]))


__all__ = ["CountModel", "backup_pair", "estimated_mdp", "init_model", "plan", "update_model"]
