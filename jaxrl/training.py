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

**Hyperparameters are arguments.** Every learner builds its Trainer from a :class:`Program`:
the same three functions with the hyperparameters as their first argument (the learner's
config, whose numeric fields the program reads at trace time), bound to the validated config
by :meth:`Trainer.from_program`. ``trainer.with_hparams(h)`` binds the same program to other
values without running any learner code, so a sweep traces the program once per structural
group with the numeric fields as arrays (``jax.vmap`` over them) and the compiled program
serves every value (:mod:`jaxrl.workflow.sweep`). A Trainer built from plain closures
(``Trainer(init, update, num_updates)``) has no program: sweeps call its ``make_trainer``
inside the trace instead.

Metric conventions (read by sweeps, the CLI and plots): ``"env_steps"`` is the cumulative
number of environment steps after the update; ``"episode_return"`` is the mean undiscounted
return of episodes finished during the update (``nan`` when none finished).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax

Carry = Any
Metrics = dict[str, jax.Array]


def _identity_finalize(carry: Carry, metrics: Metrics) -> tuple[Carry, Metrics]:
    return carry, metrics


def _program_identity_finalize(hparams: Any, carry: Carry, metrics: Metrics) -> Any:
    del hparams
    return carry, metrics


class _Bound:
    """``fn`` with ``hparams`` as its first argument (a ``functools.partial`` would merge
    into a partial ``fn``, hiding which function it binds)."""

    def __init__(self, fn: Callable[..., Any], hparams: Any):
        self.fn, self.hparams = fn, hparams

    def __call__(self, *args: Any) -> Any:
        return self.fn(self.hparams, *args)

    def __repr__(self) -> str:
        return f"bound({self.fn!r})"


class Program(NamedTuple):
    """A training run's functions with its hyperparameters ``h`` (for a learner: its config,
    numeric fields possibly traced) as their first argument. Pure; ``h`` is only read."""

    init: Callable[[Any, jax.Array], Carry]  # (h, key) -> carry
    update: Callable[[Any, Carry], tuple[Carry, Metrics]]  # (h, carry) -> (carry, metrics)
    finalize: Callable[[Any, Carry, Metrics], Any] = _program_identity_finalize


@dataclasses.dataclass(frozen=True)
class Trainer:
    """A pure training run split into ``init`` / ``update`` / ``finalize``."""

    init: Callable[[jax.Array], Carry]
    update: Callable[[Carry], tuple[Carry, Metrics]]
    num_updates: int
    finalize: Callable[[Carry, Metrics], Any] = _identity_finalize
    params: Callable[[Carry], Any] | None = None  # the carry's trainable parameters
    hparams: Any = None  # what the program's functions are bound to (a learner's config)
    # The unbound functions (None: plain closures; replacing init, update or finalize with
    # dataclasses.replace drops it).
    program: Program | None = None

    @classmethod
    def from_program(
        cls,
        program: Program,
        hparams: Any,
        num_updates: int,
        params: Callable[[Carry], Any] | None = None,
    ) -> Trainer:
        """The Trainer of ``program`` bound to ``hparams``."""
        return cls(
            init=_Bound(program.init, hparams),
            update=_Bound(program.update, hparams),
            num_updates=num_updates,
            finalize=_Bound(program.finalize, hparams),
            params=params,
            hparams=hparams,
            program=program,
        )

    def with_hparams(self, hparams: Any) -> Trainer:
        """The same program bound to ``hparams`` (e.g. ``jaxrl.config.with_numeric(
        trainer.hparams, {"learning_rate": lr})`` with a traced ``lr``); no learner code runs."""
        if self.program is None:
            raise ValueError(
                "This Trainer was built from plain closures (no Program): rebuild it with "
                "make_train for other hyperparameters"
            )
        return Trainer.from_program(self.program, hparams, self.num_updates, self.params)

    def __post_init__(self):
        if self.program is not None and not self._bound():
            # A function replaced after from_program (dataclasses.replace(trainer, update=...)):
            # the program no longer describes this Trainer, which is plain closures now.
            object.__setattr__(self, "program", None)

        if not isinstance(self.num_updates, int) or self.num_updates < 1:
            raise ValueError(f"num_updates must be a positive int, got {self.num_updates!r}")
        if self.params is not None and not callable(self.params):
            raise ValueError(f"params must be None or a function of the carry, got {self.params!r}")

    def _bound(self) -> bool:
        """Whether init/update/finalize are the program's functions bound to ``hparams``."""
        pairs = zip((self.init, self.update, self.finalize), self.program, strict=True)
        return all(
            isinstance(fn, _Bound) and fn.fn is raw and fn.hparams is self.hparams
            for fn, raw in pairs
        )

    def run(self, carry: Carry, num_updates: int) -> tuple[Carry, Metrics]:
        """Run ``num_updates`` iterations from ``carry``; metrics stacked ``[num_updates]``."""

        def body(c, _):
            return self.update(c)

        return jax.lax.scan(body, carry, None, length=num_updates)

    def __call__(self, key: jax.Array) -> Any:
        carry, metrics = self.run(self.init(key), self.num_updates)
        return self.finalize(carry, metrics)


__all__ = ["Carry", "Metrics", "Program", "Trainer"]
