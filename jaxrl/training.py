"""The training-run protocol shared by every learner.

A learner's ``make_train(...)`` returns a :class:`Trainer`. Calling it, ``trainer(key)``,
runs the whole training fused into one program (``lax.scan`` over updates), so
``jax.jit(jax.vmap(trainer))(keys)`` trains a batch of seeds. The same object exposes the
pieces that segmented execution needs (checkpoint/resume, progress reporting, sweeps):

* ``init(key) -> carry``: everything a run carries (params, optimizer state, env state,
  replay buffer, keys, counters) as one pytree;
* ``update(carry) -> (carry, metrics)``: one training iteration; ``metrics`` is a flat
  dict of scalars (``lax.scan`` stacks them into ``[num_updates]`` arrays);
* ``finalize(carry, metrics) -> result``: what ``trainer(key)`` returns (by default
  ``(carry, metrics)``);
* ``params(carry) -> params`` (optional): the trainable parameters held in a carry (network
  weights, Q-tables). Sweeps flag a run as diverged when any of them is non-finite; a
  learner's policy (``make_policy``) acts with the carry or with these parameters.

Running ``init``, then ``update`` ``num_updates`` times in any segmentation, then
``finalize`` gives bit-for-bit the result of ``trainer(key)``.

Metric conventions (read by sweeps, the CLI and plots): ``"env_steps"`` is the cumulative
number of environment steps after the update; ``"episode_return"`` is the mean undiscounted
return of episodes finished during the update (``nan`` when none finished).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax

Carry = Any
Metrics = dict[str, jax.Array]


def _identity_finalize(carry: Carry, metrics: Metrics) -> tuple[Carry, Metrics]:
    return carry, metrics


@dataclasses.dataclass(frozen=True)
class Trainer:
    """A pure training run split into ``init`` / ``update`` / ``finalize``."""

    init: Callable[[jax.Array], Carry]
    update: Callable[[Carry], tuple[Carry, Metrics]]
    num_updates: int
    finalize: Callable[[Carry, Metrics], Any] = _identity_finalize
    params: Callable[[Carry], Any] | None = None  # the carry's trainable parameters

    def __post_init__(self):
        if not isinstance(self.num_updates, int) or self.num_updates < 1:
            raise ValueError(f"num_updates must be a positive int, got {self.num_updates!r}")
        if self.params is not None and not callable(self.params):
            raise ValueError(f"params must be None or a function of the carry, got {self.params!r}")

    def run(self, carry: Carry, num_updates: int) -> tuple[Carry, Metrics]:
        """Run ``num_updates`` iterations from ``carry``; metrics stacked ``[num_updates]``."""

        def body(c, _):
            return self.update(c)

        return jax.lax.scan(body, carry, None, length=num_updates)

    def __call__(self, key: jax.Array) -> Any:
        carry, metrics = self.run(self.init(key), self.num_updates)
        return self.finalize(carry, metrics)


__all__ = ["Carry", "Metrics", "Trainer"]
