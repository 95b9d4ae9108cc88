"""The run size the learner configs share: ``total_timesteps`` env steps in whole updates.

:class:`UpdateBudget` is a mixin of the frozen config dataclasses of the on-policy
(:class:`~jaxrl.agents.on_policy.RolloutBudget`) and off-policy
(:class:`~jaxrl.agents.off_policy.OffPolicyConfig`) learners.
"""

from __future__ import annotations


class UpdateBudget:
    """Derives ``num_updates`` of a config with ``total_timesteps`` and a ``steps_per_update``
    property (env steps of one update: ``num_envs`` times the steps each env takes), and checks
    that the run holds at least one update."""

    @property
    def num_updates(self) -> int:
        """Updates in the run: ``total_timesteps // steps_per_update`` (a remainder is not run)."""
        return self.total_timesteps // self.steps_per_update

    def check_budget(self, steps_formula: str) -> None:
        """``ValueError`` unless ``total_timesteps`` covers one update (for ``__post_init__``);
        ``steps_formula`` says which fields ``steps_per_update`` multiplies."""
        if self.total_timesteps < self.steps_per_update:
            raise ValueError(
                f"total_timesteps ({self.total_timesteps}) must be at least one update's "
                f"transitions, {steps_formula} = {self.steps_per_update}"
            )


__all__ = ["UpdateBudget"]
