"""The configuration every off-policy agent (DQN, DDPG, TD3, SAC) extends.

:class:`OffPolicyConfig` holds the fields of the shared loop (:mod:`.loop`): env and replay
sizes, the training-iteration schedule (``train_frequency`` env steps, then
``grad_updates_per_step`` gradient updates), the optimizer, reward scaling and observation
normalisation, and the network width. It validates itself on construction (``ValueError``
naming the field) and derives ``steps_per_update`` and (:class:`~jaxrl.agents.budget.
UpdateBudget`) ``num_updates``.
"""

from __future__ import annotations

import dataclasses

from jaxrl.agents.budget import UpdateBudget
from jaxrl.config import (
    check_choice,
    check_finite_fields,
    check_hidden_sizes,
    check_positive_int,
    check_range,
    document_fields,
)
from jaxrl.nets import ACTIVATIONS


@document_fields
@dataclasses.dataclass(frozen=True)
class OffPolicyConfig(UpdateBudget):
    """Fields shared by every off-policy agent (agents subclass it and add their own)."""

    num_envs: int = 1
    total_timesteps: int = 100_000
    learning_rate: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005  # Polyak coefficient of target updates (1.0 = hard copy)
    batch_size: int = 256
    buffer_size: int = 100_000
    learning_starts: int = 5_000  # env steps of uniform-random actions before learning
    train_frequency: int = 1  # vectorised env steps per training iteration
    grad_updates_per_step: int = 1  # gradient updates per training iteration
    reward_scaling: float = 1.0
    normalize_observations: bool = False
    max_grad_norm: float | None = None  # global-norm gradient clipping (None: off)
    hidden_sizes: tuple[int, ...] = (256, 256)
    activation: str = "relu"

    def __post_init__(self):
        check_finite_fields(self)
        for name in (
            "num_envs",
            "total_timesteps",
            "batch_size",
            "buffer_size",
            "train_frequency",
            "grad_updates_per_step",
        ):
            check_positive_int(name, getattr(self, name))
        check_positive_int("learning_starts", self.learning_starts, allow_zero=True)
        if self.buffer_size < self.batch_size:
            raise ValueError(
                f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})"
            )
        if self.buffer_size < self.num_envs:
            raise ValueError(
                f"buffer_size ({self.buffer_size}) must be >= num_envs ({self.num_envs}): "
                "one env step adds num_envs transitions"
            )
        self.check_budget("num_envs * train_frequency")
        if self.num_updates * self.steps_per_update <= self.learning_starts:
            raise ValueError(
                f"total_timesteps ({self.total_timesteps}) must exceed learning_starts "
                f"({self.learning_starts}): the run's {self.num_updates * self.steps_per_update} "
                "env steps would end before the first gradient update"
            )
        check_range("learning_rate", self.learning_rate, 0.0, low_open=True)
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("tau", self.tau, 0.0, 1.0, low_open=True)
        check_range("reward_scaling", self.reward_scaling, 0.0, low_open=True)
        if self.max_grad_norm is not None:
            check_range("max_grad_norm", self.max_grad_norm, 0.0, low_open=True)
        if not isinstance(self.normalize_observations, bool):
            raise ValueError(
                f"normalize_observations must be a bool, got {self.normalize_observations!r}"
            )
        check_hidden_sizes("hidden_sizes", self.hidden_sizes)
        check_choice("activation", self.activation, tuple(ACTIVATIONS))

    @property
    def steps_per_update(self) -> int:
        """Env steps (transitions) collected per training iteration."""
        return self.num_envs * self.train_frequency


__all__ = ["OffPolicyConfig"]
