"""Finite MDPs with explicit models: the :class:`TabularMDP` pytree and its validating builder.

Conventions: ``P[s, a, s']`` is the probability of moving to ``s'`` after action ``a`` in ``s``;
``R[s, a, s']`` is the reward of that transition. Terminal states are absorbing with zero
reward (``make_mdp`` enforces it). ``init`` is the initial-state distribution.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

ROW_SUM_TOL = 1e-5


@flax.struct.dataclass
class TabularMDP:
    """A finite MDP. Batched MDPs (from :func:`stack`) carry a leading ``[B]`` axis."""

    P: jax.Array  # [S, A, S] transition probabilities
    R: jax.Array  # [S, A, S] rewards
    gamma: jax.Array  # [] discount
    terminal: jax.Array  # [S] bool, absorbing with zero reward
    init: jax.Array  # [S] initial-state distribution

    @property
    def num_states(self) -> int:
        return self.P.shape[-1]

    @property
    def num_actions(self) -> int:
        return self.P.shape[-2]

    def expected_reward(self) -> jax.Array:
        """``r[s, a] = sum_s' P[s, a, s'] R[s, a, s']`` -> ``[S, A]`` (``[..., S, A]`` batched)."""
        return jnp.sum(self.P * self.R, axis=-1)


def _fail(msg: str) -> None:
    raise ValueError(f"Invalid MDP: {msg}")


def _as_float(x, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"Invalid MDP: {name} is not numeric ({err})") from None
    return arr


def _broadcast_reward(R: np.ndarray, S: int, A: int) -> np.ndarray:
    if R.shape == (S, A, S):
        return R
    if R.shape == (S, A):
        return np.broadcast_to(R[:, :, None], (S, A, S))
    if R.shape == (S,):
        return np.broadcast_to(R[:, None, None], (S, A, S))
    _fail(f"R has shape {R.shape}; expected [S, A, S]={(S, A, S)}, [S, A]={(S, A)} or [S]={(S,)}")
    raise AssertionError  # unreachable


def make_mdp(
    P,
    R,
    gamma: float,
    terminal=None,
    init=None,
) -> TabularMDP:
    """Validate a model and build a :class:`TabularMDP`.

    Args:
      P: ``[S, A, S]`` transition probabilities; each row ``P[s, a]`` sums to 1.
      R: rewards ``[S, A, S]``, ``[S, A]`` (expected reward of the pair) or ``[S]`` (state reward,
        as in a Markov chain), broadcast to ``[S, A, S]``.
      gamma: discount in ``[0, 1]``.
      terminal: ``[S]`` bool; terminal states are made absorbing with zero reward (their rows
        of ``P`` and ``R`` are overwritten, so they need not be valid distributions).
      init: ``[S]`` initial distribution; default uniform over non-terminal states.

    Raises:
      ValueError: naming the problem (shape, NaN/negative probabilities, rows not summing to 1,
        non-finite rewards, gamma out of range, no valid initial distribution).
    """
    P = _as_float(P, "P")
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        _fail(f"P must have shape [S, A, S], got {P.shape}")
    S, A, _ = P.shape
    if S == 0 or A == 0:
        _fail(f"P must have at least one state and one action, got shape {P.shape}")
    if np.isnan(P).any():
        _fail(f"P contains NaN at (s, a, s')={tuple(np.argwhere(np.isnan(P))[0])}")
    if (P < 0).any():
        idx = tuple(int(i) for i in np.argwhere(P < 0)[0])
        _fail(f"P has a negative probability {P[idx]} at (s, a, s')={idx}")
    if terminal is None:
        terminal = np.zeros(S, bool)
    terminal = np.asarray(terminal)
    if terminal.shape != (S,):
        _fail(f"terminal must have shape [S]={(S,)}, got {terminal.shape}")
    terminal = terminal.astype(bool)
    # Terminal rows are overwritten below (absorbing), so only non-terminal rows must sum to 1.
    sums = P.sum(-1)
    bad = (np.abs(sums - 1.0) > ROW_SUM_TOL) & ~terminal[:, None]
    if bad.any():
        s, a = (int(i) for i in np.argwhere(bad)[0])
        _fail(f"rows of P must sum to 1 (tol {ROW_SUM_TOL}); P[{s}, {a}] sums to {sums[s, a]:.6g}")
    R = _broadcast_reward(_as_float(R, "R"), S, A)
    if not np.isfinite(R).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(R))[0])
        _fail(f"R must be finite; R{list(idx)} = {R[idx]}")
    g = _as_float(gamma, "gamma")
    if g.shape != () or not (0.0 <= float(g) <= 1.0):
        _fail(f"gamma must be a scalar in [0, 1], got {gamma!r}")

    P = P.copy()
    R = np.array(R, copy=True)
    P[terminal] = np.eye(S)[terminal][:, None, :]
    R[terminal] = 0.0

    if init is None:
        if terminal.all():
            _fail("no valid initial distribution: every state is terminal")
        init = (~terminal).astype(np.float64) / (~terminal).sum()
    init = _as_float(init, "init")
    if init.shape != (S,):
        _fail(f"init must have shape [S]={(S,)}, got {init.shape}")
    if not np.isfinite(init).all() or (init < 0).any() or init.sum() <= 0:
        _fail(
            "no valid initial distribution: init must be finite, non-negative, with positive mass"
        )
    if np.abs(init.sum() - 1.0) > ROW_SUM_TOL:
        _fail(f"init must sum to 1 (tol {ROW_SUM_TOL}), sums to {init.sum():.6g}")

    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    return TabularMDP(
        P=jnp.asarray(P, dtype),
        R=jnp.asarray(R, dtype),
        gamma=jnp.asarray(float(g), dtype),
        terminal=jnp.asarray(terminal),
        init=jnp.asarray(init, dtype),
    )


def stack(mdps: Sequence[TabularMDP]) -> TabularMDP:
    """Stack MDPs of equal shape along a new leading axis ``[B]`` (for ``jax.vmap``)."""
    mdps = list(mdps)
    if not mdps:
        raise ValueError("stack needs at least one MDP")
    shape = mdps[0].P.shape
    for i, m in enumerate(mdps):
        if m.P.shape != shape:
            raise ValueError(
                f"stack needs MDPs of equal shape: MDP 0 has P {shape}, MDP {i} has P {m.P.shape}"
            )
    return jax.tree.map(lambda *xs: jnp.stack(xs), *mdps)


__all__ = ["TabularMDP", "make_mdp", "stack"]
