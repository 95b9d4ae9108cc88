"""Sampling interface to a tabular MDP: :class:`TabularEnv` follows the common env protocol.

Observations are state indices (``int32`` scalars). The model travels in ``EnvParams`` (as a
:class:`~envs.tabular.sparse.SparseMDP`), so a batch of different MDPs can be vmapped over
``params``. Successors are sampled by inverse CDF over the ``K`` stored successors of
``(s, a)``: one uniform number and ``O(K)`` work per step, whatever the number of states.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Discrete
from envs.tabular.mdp import TabularMDP
from envs.tabular.sparse import SparseMDP, to_sparse


@flax.struct.dataclass
class TabularEnvState:
    state: jax.Array  # [] int32 current state index
    time: jax.Array  # [] int32 steps taken in this episode


@flax.struct.dataclass
class TabularEnvParams:
    model: SparseMDP  # the MDP, sparse form ([S, A, K] successors)
    max_steps_in_episode: jax.Array  # [] int32 time limit, reported as truncation


def sample_successor(
    key: jax.Array, model: SparseMDP, s: jax.Array, a: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Sample ``s' ~ P[s, a]``; returns ``(s', R[s, a, s'])``."""
    probs = model.probs[s, a]  # [K]
    cdf = jnp.cumsum(probs)
    u = jax.random.uniform(key, dtype=cdf.dtype) * cdf[-1]
    k = jnp.sum(cdf[:-1] <= u).astype(jnp.int32)
    return model.next_states[s, a, k], model.rewards[s, a, k]


class TabularEnv(Environment[TabularEnvState, TabularEnvParams]):
    """A :class:`TabularMDP` (or :class:`SparseMDP`) as an environment.

    ``terminated`` is true on entering a terminal state; ``truncated`` when
    ``max_steps_in_episode`` steps have been taken without termination.
    """

    def __init__(self, mdp: TabularMDP | SparseMDP, max_steps_in_episode: int = 1000):
        if isinstance(mdp, TabularMDP):
            mdp = to_sparse(mdp)
        if not isinstance(mdp, SparseMDP):
            raise TypeError(f"TabularEnv needs a TabularMDP or SparseMDP, got {type(mdp).__name__}")
        if mdp.next_states.ndim != 3:
            raise ValueError(
                "TabularEnv takes one MDP; for a batch, vmap over params built with "
                "TabularEnv.params_for(stacked_mdp)"
            )
        if int(max_steps_in_episode) < 1:
            raise ValueError(f"max_steps_in_episode must be >= 1, got {max_steps_in_episode}")
        self.model = mdp
        self.max_steps_in_episode = int(max_steps_in_episode)

    @property
    def num_states(self) -> int:
        return self.model.num_states

    @property
    def num_actions(self) -> int:
        return self.model.num_actions

    @property
    def default_params(self) -> TabularEnvParams:
        return TabularEnvParams(
            model=self.model,
            max_steps_in_episode=jnp.asarray(self.max_steps_in_episode, jnp.int32),
        )

    def params_for(
        self, mdp: TabularMDP | SparseMDP, max_steps_in_episode: int | None = None
    ) -> TabularEnvParams:
        """Params for another MDP (possibly batched ``[B, ...]``) of the same shape as this one."""
        model = to_sparse(mdp) if isinstance(mdp, TabularMDP) else mdp
        if model.next_states.shape[-3:-1] != self.model.next_states.shape[-3:-1]:
            raise ValueError(
                f"params_for: MDP has {model.next_states.shape[-3:-1]} (S, A), env has "
                f"{self.model.next_states.shape[-3:-1]}"
            )
        steps = self.max_steps_in_episode if max_steps_in_episode is None else max_steps_in_episode
        steps = jnp.broadcast_to(jnp.asarray(steps, jnp.int32), model.gamma.shape)
        return TabularEnvParams(model=model, max_steps_in_episode=steps)

    def reset(
        self, key: jax.Array, params: TabularEnvParams | None = None
    ) -> tuple[jax.Array, TabularEnvState]:
        params = self._params(params)
        init = params.model.init
        cdf = jnp.cumsum(init)
        u = jax.random.uniform(key, dtype=cdf.dtype) * cdf[-1]
        s = jnp.sum(cdf[:-1] <= u).astype(jnp.int32)
        return s, TabularEnvState(state=s, time=jnp.zeros((), jnp.int32))

    def step(
        self,
        key: jax.Array,
        state: TabularEnvState,
        action: jax.Array,
        params: TabularEnvParams | None = None,
    ) -> StepResult:
        params = self._params(params)
        s_next, reward = sample_successor(key, params.model, state.state, action)
        time = state.time + 1
        terminated = params.model.terminal[s_next]
        truncated = jnp.logical_and(time >= params.max_steps_in_episode, ~terminated)
        new_state = TabularEnvState(state=s_next, time=time)
        return s_next, new_state, reward, terminated, truncated, {}

    def observation_space(self, params: TabularEnvParams | None = None) -> Discrete:
        return Discrete(self.num_states)

    def action_space(self, params: TabularEnvParams | None = None) -> Discrete:
        return Discrete(self.num_actions)


__all__ = ["TabularEnv", "TabularEnvParams", "TabularEnvState", "sample_successor"]
