"""Tabular MDPs with explicit models, a library of textbook problems, and a sampling env.

Core (lead): :class:`TabularMDP`, :func:`make_mdp`, :func:`stack`, :class:`SparseMDP`,
:func:`to_sparse`, :func:`to_dense`, :class:`TabularEnv`.
Problems: gridworlds (:mod:`~envs.tabular.gridworld`, :mod:`~envs.tabular.problems`), small
textbook MDPs (:mod:`~envs.tabular.small_mdps`), random Garnets (:mod:`~envs.tabular.garnet`)
and Gymnasium toy-text models (:mod:`~envs.tabular.gymnasium_adapter`).
"""

from envs.tabular.env import TabularEnv, TabularEnvParams, TabularEnvState, sample_successor
from envs.tabular.garnet import garnet, garnet_from_seed, garnet_sparse
from envs.tabular.gridworld import (
    DIRECTIONS,
    GridInfo,
    grid_info,
    gridworld,
    gridworld_with_info,
    open_grid_sparse,
)
from envs.tabular.gymnasium_adapter import from_gymnasium, gymnasium_mdp
from envs.tabular.mdp import TabularMDP, make_mdp, stack
from envs.tabular.problems import (
    GRID_PROBLEMS,
    cliff_walking,
    frozen_lake,
    frozen_lake_8x8,
    lecture_gridworld,
    problem_grid_info,
    russell_norvig_4x3,
    sutton_barto_4x4,
    sutton_barto_5x5,
    windy_gridworld,
)
from envs.tabular.small_mdps import (
    chain,
    gamblers_problem,
    markov_chain,
    maximization_bias,
    maximization_bias_action_mask,
    random_walk,
    six_state_decision,
)
from envs.tabular.sparse import SparseMDP, make_sparse_mdp, to_dense, to_sparse

__all__ = [
    "DIRECTIONS",
    "GRID_PROBLEMS",
    "GridInfo",
    "SparseMDP",
    "TabularEnv",
    "TabularEnvParams",
    "TabularEnvState",
    "TabularMDP",
    "chain",
    "cliff_walking",
    "frozen_lake",
    "frozen_lake_8x8",
    "from_gymnasium",
    "gamblers_problem",
    "garnet",
    "garnet_from_seed",
    "garnet_sparse",
    "grid_info",
    "gridworld",
    "gridworld_with_info",
    "gymnasium_mdp",
    "lecture_gridworld",
    "make_mdp",
    "make_sparse_mdp",
    "markov_chain",
    "open_grid_sparse",
    "maximization_bias",
    "maximization_bias_action_mask",
    "problem_grid_info",
    "random_walk",
    "russell_norvig_4x3",
    "sample_successor",
    "six_state_decision",
    "stack",
    "sutton_barto_4x4",
    "sutton_barto_5x5",
    "to_dense",
    "to_sparse",
    "windy_gridworld",
]
