"""Exact import of Gymnasium's model-carrying toy-text envs, Taxi's per-transition termination."""

import jax
import numpy as np
import pytest

from envs.tabular import from_gymnasium
from jaxrl import dp

gym = pytest.importorskip("gymnasium")

TAXI = next(
    (v for v in ("Taxi-v4", "Taxi-v3") if v in gym.envs.registry), None
)  # gymnasium 1.x has only v4 (v3 is deprecated and raises)


def gym_value_iteration(env, gamma: float, sweeps: int = 10_000) -> np.ndarray:
    """Optimal values straight from Gymnasium's ``P``: a terminated outcome has no future."""
    P = env.unwrapped.P
    S, A = env.observation_space.n, env.action_space.n
    v = np.zeros(S)
    for _ in range(sweeps):
        q = np.array([[sum(p * (r + (0.0 if t else gamma * v[s2])) for p, s2, r, t in P[s][a])
                       for a in range(A)] for s in range(S)])  # fmt: skip
        v_new = q.max(1)
        if np.array_equal(v_new, v):
            return v
        v = v_new
    raise AssertionError("reference value iteration did not converge")


@pytest.mark.skipif(TAXI is None, reason="no Taxi env in this gymnasium")
def test_taxi_imports_exactly_with_a_sink_state():
    env = gym.make(TAXI)
    with jax.enable_x64(True):
        mdp = from_gymnasium(env, gamma=1.0)
        S = env.observation_space.n
        assert mdp.num_states == S + 1 and mdp.num_actions == 6
        assert np.flatnonzero(np.asarray(mdp.terminal)).tolist() == [S]  # only the sink
        init = np.asarray(mdp.init)
        np.testing.assert_array_equal(init[:S], env.unwrapped.initial_state_distrib)
        assert init[S] == 0.0
        res = dp.value_iteration(mdp, tol=1e-10)
        assert bool(res.converged)
        want = gym_value_iteration(env, 1.0)
        np.testing.assert_allclose(np.asarray(res.values)[:S], want, atol=1e-9)
        # the sink is entered exactly by the terminated (drop-off) outcomes, reward +20
        term = [(s, a) for s in range(S) for a in range(6) if env.unwrapped.P[s][a][0][3]]
        assert term and all(float(mdp.P[s, a, S]) == 1.0 for s, a in term)
        assert all(float(mdp.R[s, a, S]) == 20.0 for s, a in term)


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
def test_per_state_termination_keeps_gymnasium_states(env_id):
    env = gym.make(env_id)
    with jax.enable_x64(True):
        mdp = from_gymnasium(env, gamma=0.95)
        assert mdp.num_states == env.observation_space.n  # no sink added
        res = dp.value_iteration(mdp, tol=1e-12)
        live = ~np.asarray(mdp.terminal)  # Gymnasium's P moves on from terminal states (an
        # episode never does); ours absorbs there with value 0
        assert live.sum() < mdp.num_states and np.all(np.asarray(res.values)[~live] == 0)
        want = gym_value_iteration(env, 0.95)
        np.testing.assert_allclose(np.asarray(res.values)[live], want[live], atol=1e-9)
