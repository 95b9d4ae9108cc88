"""The frozen, self-validating configuration of every tabular learner."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from jaxrl.config import (
    check_choice,
    check_divisible,
    check_finite_fields,
    check_policy_rows,
    check_positive_int,
    check_range,
    document_fields,
    is_concrete,
)

ALGORITHMS = (
    "td0",
    "mc",
    "sarsa",
    "q_learning",
    "expected_sarsa",
    "double_q_learning",
    "model_based",
)
PREDICTION = ("td0", "mc")  # evaluate ``policy``; learn ``v [S]``
ALPHA_SCHEDULES = ("constant", "visit")
Q_INITS = ("zeros", "constant", "random")


@document_fields
@dataclasses.dataclass(frozen=True)
class TabularConfig:
    """Settings of a tabular TD / MC / model-based learner. Whether ``temperature`` and
    ``gamma`` are ``None`` is structural (listed below with their numeric values).

    Attributes:
      algorithm: ``"td0"`` / ``"mc"`` (prediction of ``policy``), ``"sarsa"``,
        ``"q_learning"``, ``"expected_sarsa"``, ``"double_q_learning"`` or ``"model_based"``
        (certainty equivalence: count-based model, planned with :mod:`jaxrl.dp` after every
        episode; see :mod:`jaxrl.tabular.model_based`).
      num_episodes: training episodes (one ``Trainer`` update each).
      max_episode_steps: an episode that reaches this many steps without terminating is
        truncated (bootstrapped through), on top of the env's own time limit.
      alpha: constant step size (``alpha_schedule="constant"``).
      alpha_schedule: ``"constant"``, or ``"visit"``: ``alpha = alpha_c / (alpha_c + n)`` with
        ``n`` the number of earlier updates of the entry (``alpha_c = 1``: sample averages).
      epsilon: epsilon-greedy exploration (greedy ties broken uniformly at random).
      temperature: Boltzmann (softmax) exploration with this temperature when set.
      gamma: discount; ``None`` takes the MDP's (``env_params.model.gamma``).
      q_init: initial tables: ``"zeros"``, ``"constant"`` (``q_init_value``, e.g. optimistic)
        or ``"random"`` (uniform in ``+-q_init_scale``). Also initialises ``v`` for prediction.
      policy: the policy evaluated by ``td0`` / ``mc``: ``[S, A]`` probabilities or ``[S]``
        integer actions (``None``: uniform random). Not part of equality/hash.
      action_mask: ``[S, A]`` bool legal actions (``None``: all): exploration, maxima and
        argmaxes use legal actions only (e.g. Example 6.7's two actions in A). Not part of
        equality/hash.
      mc_first_visit: first-visit instead of every-visit Monte Carlo.
      count_visits: keep the ``[S, A]`` (``[S]``) update counts (``TabularResult.counts``).
        Always on when the step size needs them (``alpha_schedule="visit"``); turning it off
        saves one scatter per step (throughput benchmarks).
      planning_sweeps: ``model_based``: value-iteration sweeps (warm-started) at the end of
        every episode (step mode: every update).
      num_steps: when set, train by steps instead of episodes: a continuing stream with
        auto-reset, ``num_steps`` env steps per run in updates of ``steps_per_update`` steps
        (fixed-length ``lax.scan``; the fast mode for large batches on accelerators).
      total_timesteps: the same env-step budget under the name every learner shares
        (``jaxrl train --total-timesteps``); set at most one of ``num_steps`` and
        ``total_timesteps`` (:attr:`budget_steps` is the one set).
      steps_per_update: env steps per update in step mode.
      scan_unroll: ``unroll`` of the step-mode ``lax.scan``.
      episode_chunk: steps between the episode loop's tests for the end of the episode
        (under ``vmap`` each test selects the whole carry, so testing less often is faster;
        a finished episode sits out the rest of its chunk as no-ops).
    """

    algorithm: str = "q_learning"
    num_episodes: int = 500
    max_episode_steps: int = 1000
    alpha: float = 0.1
    alpha_schedule: str = "constant"
    alpha_c: float = 1.0
    epsilon: float = 0.1
    temperature: float | None = None
    gamma: float | None = None
    q_init: str = "zeros"
    q_init_value: float = 0.0
    q_init_scale: float = 1e-3
    policy: Any = dataclasses.field(default=None, compare=False)
    action_mask: Any = dataclasses.field(default=None, compare=False)
    mc_first_visit: bool = False
    count_visits: bool = True
    planning_sweeps: int = 25
    num_steps: int | None = None
    total_timesteps: int | None = None
    steps_per_update: int = 1000
    scan_unroll: int = 1
    episode_chunk: int = 4

    def __post_init__(self):
        check_finite_fields(self)
        check_choice("algorithm", self.algorithm, ALGORITHMS)
        check_positive_int("num_episodes", self.num_episodes)
        check_positive_int("max_episode_steps", self.max_episode_steps)
        check_range("alpha", self.alpha, 0.0)
        check_choice("alpha_schedule", self.alpha_schedule, ALPHA_SCHEDULES)
        check_range("alpha_c", self.alpha_c, 0.0, low_open=True)
        check_range("epsilon", self.epsilon, 0.0, 1.0)
        if self.temperature is not None:
            check_range("temperature", self.temperature, 0.0, low_open=True)
        if self.gamma is not None:
            check_range("gamma", self.gamma, 0.0, 1.0)
        check_choice("q_init", self.q_init, Q_INITS)
        check_range("q_init_scale", self.q_init_scale, 0.0)
        for flag in ("mc_first_visit", "count_visits"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"{flag} must be a bool, got {getattr(self, flag)!r}")
        check_positive_int("planning_sweeps", self.planning_sweeps)
        check_positive_int("steps_per_update", self.steps_per_update)
        check_positive_int("scan_unroll", self.scan_unroll)
        check_positive_int("episode_chunk", self.episode_chunk)
        if self.num_steps is not None and self.total_timesteps is not None:
            raise ValueError(
                f"num_steps ({self.num_steps}) and total_timesteps ({self.total_timesteps}) are "
                "the same env-step budget: set one of them"
            )
        name = "num_steps" if self.num_steps is not None else "total_timesteps"
        if self.budget_steps is not None:
            check_positive_int(name, self.budget_steps)
            if self.budget_steps < self.steps_per_update:
                raise ValueError(
                    f"{name} ({self.budget_steps}) must be at least steps_per_update "
                    f"({self.steps_per_update}), the env steps of one update"
                )
            check_divisible(name, self.budget_steps, self.steps_per_update, name)
            if self.algorithm == "mc":
                raise ValueError(f"algorithm 'mc' needs episodes: leave {name}=None")
        if self.policy is not None:
            if self.algorithm not in PREDICTION:
                raise ValueError(
                    f"policy is the policy evaluated by 'td0'/'mc'; algorithm {self.algorithm!r} "
                    "learns its own (leave policy=None)"
                )
            object.__setattr__(self, "policy", _check_policy_values(self.policy))
        if self.action_mask is not None:
            mask = np.asarray(self.action_mask)
            if mask.dtype != bool or mask.ndim != 2:
                raise ValueError(
                    f"action_mask must be a [S, A] bool array, got {mask.dtype} {mask.shape}"
                )
            if not mask.any(-1).all():
                raise ValueError(
                    f"action_mask: state {int(np.argmin(mask.any(-1)))} has no legal action"
                )
            object.__setattr__(self, "action_mask", mask)

    @property
    def tracks_counts(self) -> bool:
        """Whether the learner keeps update counts (``count_visits`` or the visit schedule)."""
        return self.count_visits or self.alpha_schedule == "visit"

    @property
    def is_prediction(self) -> bool:
        """``td0`` / ``mc``: learn ``v`` of a fixed policy."""
        return self.algorithm in PREDICTION

    @property
    def budget_steps(self) -> int | None:
        """The env steps of step mode (``num_steps`` or ``total_timesteps``); ``None``:
        episode mode."""
        return self.num_steps if self.num_steps is not None else self.total_timesteps

    @property
    def num_updates(self) -> int:
        """Trainer updates: episodes, or ``budget_steps / steps_per_update`` in step mode."""
        if self.budget_steps is None:
            return self.num_episodes
        return self.budget_steps // self.steps_per_update


def _check_policy_values(policy: Any) -> np.ndarray:
    """``policy`` as a NumPy array: ``[S]`` ints or ``[S, A]`` probabilities with unit rows."""
    if not is_concrete(policy):
        raise ValueError("TabularConfig.policy must be a concrete array, not a traced value")
    p = np.asarray(policy)
    if np.issubdtype(p.dtype, np.integer):
        if p.ndim != 1 or (p < 0).any():
            raise ValueError(
                f"policy: integer policies are [S] non-negative actions, got shape {p.shape}"
            )
        return p.astype(np.int32)
    p = p.astype(np.float64)
    if p.ndim != 2:
        raise ValueError(
            f"policy must have shape [S, A] (probabilities) or [S] (ints), got {p.shape}"
        )
    check_policy_rows("policy", p)
    return p


__all__ = ["ALGORITHMS", "PREDICTION", "TabularConfig"]
