"""Tabular MDPs from Gymnasium toy-text envs (FrozenLake, CliffWalking, Taxi, ...).

Gymnasium is optional: :func:`from_gymnasium` only reads the env's model
``env.unwrapped.P[s][a] = [(prob, next_state, reward, terminated), ...]``;
:func:`gymnasium_mdp` imports gymnasium to build the env by id.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.tabular.mdp import TabularMDP, make_mdp


def from_gymnasium(env: Any, gamma: float = 1.0, init=None) -> TabularMDP:
    """Convert a Gymnasium env with an explicit model (``env.unwrapped.P``).

    * ``P[s, a, s']`` sums the probabilities of the outcomes reaching ``s'``; ``R[s, a, s']``
      is their probability-weighted mean reward (exact expected rewards).
    * A state entered by an outcome with ``terminated=True`` becomes terminal (absorbing with
      zero reward), e.g. CliffWalking's goal 47, whose Gymnasium ``P`` is not absorbing.
      A state entered both with and without termination cannot be represented: ValueError.
    * ``init`` defaults to ``env.unwrapped.initial_state_distrib`` when present.

    Args:
      env: a Gymnasium env (wrapped or not) with discrete observation and action spaces.
      gamma: discount (Gymnasium envs define none).
      init: optional ``[S]`` initial distribution.
    """
    base = getattr(env, "unwrapped", env)
    model = getattr(base, "P", None)
    if not isinstance(model, dict):
        raise ValueError(
            f"from_gymnasium: {type(base).__name__} has no explicit model dict `unwrapped.P` "
            "(toy-text envs like FrozenLake-v1 and CliffWalking-v1 have one)"
        )
    try:
        S = int(env.observation_space.n)
        A = int(env.action_space.n)
    except AttributeError:
        raise ValueError(
            "from_gymnasium: env needs Discrete observation and action spaces"
        ) from None
    P = np.zeros((S, A, S))
    PR = np.zeros((S, A, S))
    done = np.zeros((S, S), bool)  # done[s, s']: some (s, a) enters s' with terminated=True
    live = np.zeros((S, S), bool)  # live[s, s']: ... with terminated=False
    for s in range(S):
        for a in range(A):
            try:
                outcomes = model[s][a]
            except (KeyError, IndexError, TypeError):
                raise ValueError(
                    f"from_gymnasium: env.unwrapped.P has no entry for ({s}, {a})"
                ) from None
            for prob, s2, reward, terminated, *_ in outcomes:
                if prob <= 0:
                    continue
                P[s, a, s2] += prob
                PR[s, a, s2] += prob * reward
                (done if terminated else live)[s, s2] = True
    terminal = done.any(0)
    # Transitions out of terminal states are dropped (they become absorbing), so only
    # non-terminal sources can contradict a state's terminal flag.
    both = np.flatnonzero(terminal & live[~terminal].any(0))
    if both.size:
        raise ValueError(
            f"from_gymnasium: state {int(both[0])} is entered both with terminated=True and "
            "False; a TabularMDP's terminal flag is per state"
        )
    R = np.where(P > 0, PR / np.where(P > 0, P, 1.0), 0.0)
    if init is None and hasattr(base, "initial_state_distrib"):
        init = np.asarray(base.initial_state_distrib, np.float64)
    return make_mdp(P, R, gamma, terminal=terminal, init=init)


def gymnasium_mdp(env_id: str, gamma: float = 1.0, **make_kwargs) -> TabularMDP:
    """``from_gymnasium(gymnasium.make(env_id, **make_kwargs), gamma)``."""
    try:
        import gymnasium
    except ImportError as err:
        raise ImportError(
            "gymnasium_mdp needs gymnasium (`pip install gymnasium`, or jaxrl's [dev] extra); "
            "the built-in envs.tabular.frozen_lake / cliff_walking need nothing extra"
        ) from err
    return from_gymnasium(gymnasium.make(env_id, **make_kwargs), gamma=gamma)


__all__ = ["from_gymnasium", "gymnasium_mdp"]
