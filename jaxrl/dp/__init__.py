"""Dynamic programming on tabular MDPs: evaluation, control, finite horizon.

Every function takes one dense :class:`envs.tabular.TabularMDP` or sparse
:class:`envs.tabular.SparseMDP` (same code path), is pure and jittable, and vmaps over a stacked
batch of MDPs (``envs.tabular.stack``), over policies and over ``gamma``
(``jax.vmap(lambda g: value_iteration(mdp.replace(gamma=g)))``). Input checks run before
tracing and raise ``ValueError`` naming the problem.

Backups: :func:`q_values`, :func:`greedy_policy`, :func:`policy_chain`.
Evaluation: :func:`policy_evaluation`, :func:`policy_evaluation_exact`,
:func:`policy_evaluation_amg` (GMRES with an algebraic multigrid preconditioner, built by
:func:`amg_setup`; :mod:`jaxrl.dp.multigrid`), :func:`markov_chain_values`.
Control: :func:`value_iteration`, :func:`policy_iteration`, :func:`modified_policy_iteration`,
:func:`inexact_policy_iteration` (Krylov evaluation; ``preconditioner="amg"``,
``start="uniform"``), :func:`anchored_value_iteration`,
:func:`anderson_value_iteration` (all return a :class:`DPResult`, share the stop rules and the
``stop="span"`` certificate of :mod:`jaxrl.dp.gpi`). Finite horizon: :func:`finite_horizon_values`.
Scale: :func:`memory_estimate`, :func:`check_memory`, :func:`device_free_bytes`.
"""

from jaxrl.dp.accelerated import anchored_value_iteration, anderson_value_iteration
from jaxrl.dp.backup import (
    expected_next,
    greedy_policy,
    policy_chain,
    q_values,
    uniform_policy,
)
from jaxrl.dp.control import (
    modified_policy_iteration,
    policy_iteration,
    value_iteration,
)
from jaxrl.dp.evaluation import (
    EvaluationResult,
    markov_chain_values,
    policy_evaluation,
    policy_evaluation_exact,
)
from jaxrl.dp.finite_horizon import FiniteHorizonResult, finite_horizon_values
from jaxrl.dp.gpi import DPResult
from jaxrl.dp.krylov import AMGEvaluation, inexact_policy_iteration, policy_evaluation_amg
from jaxrl.dp.memory import MemoryEstimate, check_memory, device_free_bytes, memory_estimate
from jaxrl.dp.multigrid import AMGHierarchy, AMGOptions, amg_setup

__all__ = [
    "AMGEvaluation",
    "AMGHierarchy",
    "AMGOptions",
    "DPResult",
    "EvaluationResult",
    "FiniteHorizonResult",
    "MemoryEstimate",
    "amg_setup",
    "anchored_value_iteration",
    "anderson_value_iteration",
    "check_memory",
    "device_free_bytes",
    "expected_next",
    "finite_horizon_values",
    "greedy_policy",
    "inexact_policy_iteration",
    "markov_chain_values",
    "memory_estimate",
    "modified_policy_iteration",
    "policy_chain",
    "policy_evaluation",
    "policy_evaluation_amg",
    "policy_evaluation_exact",
    "policy_iteration",
    "q_values",
    "uniform_policy",
    "value_iteration",
]
