"""Tabular MDPs from Gymnasium toy-text envs (FrozenLake, CliffWalking, Taxi, ...).

Termination per transition (Taxi) is imported exactly with one added absorbing sink state;
see :func:`from_gymnasium`.

Gymnasium is optional: :func:`from_gymnasium` only reads the env's model
``env.unwrapped.P[s][a] = [(prob, next_state, reward, terminated), ...]``;
:func:`gymnasium_mdp` imports gymnasium to build the env by id.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.tabular.mdp import TabularMDP, make_mdp


def _outcomes(model, S: int, A: int):
    """``[(s, a, prob, s2, reward, terminated)]`` with positive probability."""
    out = []
    for s in range(S):
        for a in range(A):
            try:
                outcomes = model[s][a]
            except (KeyError, IndexError, TypeError):
                raise ValueError(
                    f"from_gymnasium: env.unwrapped.P has no entry for ({s}, {a})"
                ) from None
            for prob, s2, reward, terminated, *_ in outcomes:
                if prob > 0:
                    out.append((s, a, float(prob), int(s2), float(reward), bool(terminated)))
    return out


def from_gymnasium(env: Any, gamma: float = 1.0, init=None) -> TabularMDP:
    """Convert a Gymnasium env with an explicit model (``env.unwrapped.P``), exactly.

    Gymnasium marks termination per *transition* (``(prob, s', reward, terminated)``); a
    :class:`TabularMDP` marks it per *state*. Two cases:

    * **Per-state termination** (FrozenLake, CliffWalking): every state entered with
      ``terminated=True`` is entered only that way. Such states become terminal (absorbing
      with zero reward), e.g. CliffWalking's goal 47, whose Gymnasium ``P`` is not absorbing;
      ``S`` is Gymnasium's.
    * **Per-transition termination** (Taxi: a drop-off at the destination terminates, yet the
      same next state is also entered by ordinary moves): one absorbing, zero-reward *sink*
      state with index ``S`` is added, every ``terminated=True`` outcome leads to it (keeping
      its probability and reward), and every other outcome keeps its Gymnasium next state.
      States ``0..S-1`` keep their numbers and their Gymnasium transitions; ``init`` gets a
      0 for the sink. The model has ``S + 1`` states and is exact: the value of every original
      state equals the value of Gymnasium's episodic model (termination = no future reward).

    ``P[s, a, s']`` sums the probabilities of the outcomes reaching ``s'``; ``R[s, a, s']`` is
    their probability-weighted mean reward (exact expected rewards). ``init`` defaults to
    ``env.unwrapped.initial_state_distrib`` when present.

    Args:
      env: a Gymnasium env (wrapped or not) with discrete observation and action spaces.
      gamma: discount (Gymnasium envs define none).
      init: optional initial distribution, ``[S]`` (or ``[S + 1]`` with the sink).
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
    outcomes = _outcomes(model, S, A)
    done = np.zeros(S, bool)  # entered by some outcome with terminated=True
    for _, _, _, s2, _, terminated in outcomes:
        done[s2] |= terminated
    # Transitions out of terminal states would be dropped (absorbing), so only non-terminal
    # sources can contradict a state's terminal flag.
    live = np.zeros(S, bool)
    for s, _, _, s2, _, terminated in outcomes:
        live[s2] |= (not terminated) and not done[s]
    sink = bool((done & live).any())
    n = S + 1 if sink else S
    P = np.zeros((n, A, n))
    PR = np.zeros((n, A, n))
    for s, a, prob, s2, reward, terminated in outcomes:
        target = S if (sink and terminated) else s2
        P[s, a, target] += prob
        PR[s, a, target] += prob * reward
    terminal = np.zeros(n, bool)
    if sink:
        terminal[S] = True
    else:
        terminal[:] = done
    R = np.where(P > 0, PR / np.where(P > 0, P, 1.0), 0.0)
    if init is None and hasattr(base, "initial_state_distrib"):
        init = np.asarray(base.initial_state_distrib, np.float64)
    if init is not None and sink:
        init = np.asarray(init, np.float64)
        if init.shape == (S,):
            init = np.append(init, 0.0)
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
