"""Tabular MDPs with explicit models, a library of textbook problems, and a sampling env.

Core (lead): :class:`TabularMDP`, :func:`make_mdp`, :func:`stack`, :class:`SparseMDP`,
:func:`to_sparse`, :func:`to_dense`, :class:`TabularEnv`. Problems: see ``problems``.
"""

from envs.tabular.env import TabularEnv, TabularEnvParams, TabularEnvState, sample_successor
from envs.tabular.mdp import TabularMDP, make_mdp, stack
from envs.tabular.sparse import SparseMDP, make_sparse_mdp, to_dense, to_sparse

__all__ = [
    "SparseMDP",
    "TabularEnv",
    "TabularEnvParams",
    "TabularEnvState",
    "TabularMDP",
    "make_mdp",
    "make_sparse_mdp",
    "sample_successor",
    "stack",
    "to_dense",
    "to_sparse",
]
