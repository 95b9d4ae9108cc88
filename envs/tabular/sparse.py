"""Sparse transition models: ``K`` successors per state-action pair.

Many MDPs have few successors per ``(s, a)`` (gridworlds: 1-3, Garnet: the branching factor).
:class:`SparseMDP` stores successor indices, probabilities and rewards as ``[S, A, K]``
arrays, so memory and work per sweep are ``O(S A K)`` instead of ``O(S^2 A)`` — this is what
lets ``S = 10^6`` fit on a device. Padding slots have probability 0 and point at ``s`` itself.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from envs.tabular.mdp import ROW_SUM_TOL, TabularMDP


@flax.struct.dataclass
class SparseMDP:
    """A finite MDP with at most ``K`` successors per state-action pair."""

    next_states: jax.Array  # [S, A, K] int32 successor indices
    probs: jax.Array  # [S, A, K] their probabilities (rows sum to 1)
    rewards: jax.Array  # [S, A, K] reward of each transition
    gamma: jax.Array  # [] discount
    terminal: jax.Array  # [S] bool, absorbing with zero reward
    init: jax.Array  # [S] initial-state distribution

    @property
    def num_states(self) -> int:
        return self.next_states.shape[-3]

    @property
    def num_actions(self) -> int:
        return self.next_states.shape[-2]

    @property
    def num_successors(self) -> int:
        return self.next_states.shape[-1]

    def expected_reward(self) -> jax.Array:
        """``r[s, a] = sum_k probs[s, a, k] rewards[s, a, k]`` -> ``[S, A]``."""
        return jnp.sum(self.probs * self.rewards, axis=-1)


def to_sparse(mdp: TabularMDP, num_successors: int | None = None) -> SparseMDP:
    """Convert a (possibly batched) dense MDP; ``K`` defaults to the largest successor count.

    Must be called outside ``jit`` (``K`` is a shape). Raises ``ValueError`` if a row has more
    than ``num_successors`` non-zero entries.
    """
    P = np.asarray(mdp.P)
    R = np.asarray(mdp.R)
    counts = (P > 0).sum(-1)
    k_needed = int(counts.max())
    k = k_needed if num_successors is None else int(num_successors)
    if k < k_needed:
        raise ValueError(f"num_successors={k} but some (s, a) has {k_needed} successors")
    order = np.argsort(P <= 0, axis=-1, kind="stable")[..., :k]
    probs = np.take_along_axis(P, order, -1)
    rewards = np.take_along_axis(R, order, -1)
    S = P.shape[-1]
    self_idx = np.broadcast_to(np.arange(S)[:, None, None], order.shape)
    pad = probs <= 0
    next_states = np.where(pad, self_idx, order).astype(np.int32)
    rewards = np.where(pad, 0.0, rewards)
    return SparseMDP(
        next_states=jnp.asarray(next_states),
        probs=jnp.asarray(probs, mdp.P.dtype),
        rewards=jnp.asarray(rewards, mdp.R.dtype),
        gamma=mdp.gamma,
        terminal=mdp.terminal,
        init=mdp.init,
    )


def to_dense(sp: SparseMDP) -> TabularMDP:
    """The dense :class:`TabularMDP` of an (unbatched) sparse one (``O(S^2 A)`` memory)."""
    S, A, _ = sp.next_states.shape
    s_idx = jnp.arange(S)[:, None, None]
    a_idx = jnp.arange(A)[None, :, None]
    P = jnp.zeros((S, A, S), sp.probs.dtype).at[s_idx, a_idx, sp.next_states].add(sp.probs)
    # Expected reward per (s, a, s') when several slots share a successor: prob-weighted mean.
    pr = (
        jnp.zeros((S, A, S), sp.probs.dtype)
        .at[s_idx, a_idx, sp.next_states]
        .add(sp.probs * sp.rewards)
    )
    R = jnp.where(P > 0, pr / jnp.where(P > 0, P, 1.0), 0.0)
    return TabularMDP(P=P, R=R, gamma=sp.gamma, terminal=sp.terminal, init=sp.init)


def make_sparse_mdp(next_states, probs, rewards, gamma, terminal=None, init=None) -> SparseMDP:
    """Validate sparse arrays (``[S, A, K]``) and build a :class:`SparseMDP`.

    Same checks and conventions as :func:`envs.tabular.make_mdp`: probabilities finite,
    non-negative, rows summing to 1; rewards finite; indices in range; gamma in ``[0, 1]``;
    terminal states absorbing with zero reward; default ``init`` uniform over non-terminals.
    """
    ns = np.asarray(next_states)
    p = np.asarray(probs, np.float64)
    r = np.asarray(rewards, np.float64)
    if ns.ndim != 3 or p.shape != ns.shape or r.shape != ns.shape:
        raise ValueError(
            f"Invalid MDP: next_states, probs and rewards must share shape [S, A, K]; got "
            f"{ns.shape}, {p.shape}, {r.shape}"
        )
    S, A, K = ns.shape
    if not np.issubdtype(ns.dtype, np.integer) or (ns < 0).any() or (ns >= S).any():
        raise ValueError(f"Invalid MDP: next_states must be integers in [0, {S})")
    if np.isnan(p).any() or (p < 0).any():
        raise ValueError("Invalid MDP: probs must be non-negative and not NaN")
    sums = p.sum(-1)
    if (np.abs(sums - 1.0) > ROW_SUM_TOL).any():
        s, a = (int(i) for i in np.argwhere(np.abs(sums - 1.0) > ROW_SUM_TOL)[0])
        raise ValueError(f"Invalid MDP: probs[{s}, {a}] sums to {sums[s, a]:.6g}, not 1")
    if not np.isfinite(r).all():
        raise ValueError("Invalid MDP: rewards must be finite")
    if not (np.ndim(gamma) == 0 and 0.0 <= float(gamma) <= 1.0):
        raise ValueError(f"Invalid MDP: gamma must be a scalar in [0, 1], got {gamma!r}")
    term = np.zeros(S, bool) if terminal is None else np.asarray(terminal, bool)
    if term.shape != (S,):
        raise ValueError(f"Invalid MDP: terminal must have shape [S]={(S,)}, got {term.shape}")
    ns = np.where(term[:, None, None], np.arange(S)[:, None, None], ns).astype(np.int32)
    first = np.zeros(K)
    first[0] = 1.0
    p = np.where(term[:, None, None], first, p)
    r = np.where(term[:, None, None], 0.0, r)
    if init is None:
        if term.all():
            raise ValueError("Invalid MDP: no valid initial distribution: every state is terminal")
        init = (~term) / (~term).sum()
    init = np.asarray(init, np.float64)
    if (
        init.shape != (S,)
        or not np.isfinite(init).all()
        or (init < 0).any()
        or abs(init.sum() - 1.0) > ROW_SUM_TOL
    ):
        raise ValueError("Invalid MDP: init must be a distribution over the S states")
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    return SparseMDP(
        next_states=jnp.asarray(ns),
        probs=jnp.asarray(p, dtype),
        rewards=jnp.asarray(r, dtype),
        gamma=jnp.asarray(float(gamma), dtype),
        terminal=jnp.asarray(term),
        init=jnp.asarray(init, dtype),
    )


__all__ = ["SparseMDP", "make_sparse_mdp", "to_dense", "to_sparse"]
