"""Seed x hyperparameter sweeps as a few XLA programs.

A sweep runs ``fn(key, hparams) -> pytree`` for every (grid point, seed) pair. The pairs are
flattened onto one batch axis (point-major), run as ``jit(vmap(fn))``, split into chunks when
the batch does not fit device memory, and sharded over all devices (``jax.sharding``) when
there are several.

Keys: run ``(point, seed k)`` uses ``fold_in(key(base_seed), k)`` whatever the point, chunk,
or device count (common random numbers across configurations). For the tabular learners seed
``k`` in any batch or chunk is bit for bit seed ``k`` trained alone; for deep-RL learners it
agrees to about 1e-6 (vmapped matmuls may reduce in another order).

**Compile once.** With a :func:`config_fn`, ``make_trainer`` runs once per structural group,
on the group's first grid point (concrete values: the config checks itself as written), and
*every* numeric field of the config -- the grid's and the base config's others
(:attr:`SweepPlan.constants`) -- reaches the compiled program as an array
(:meth:`~jaxrl.training.Trainer.with_hparams`): the program does not depend on their values,
so other values (a new grid, a relaunch) reuse it, from JAX's persistent compilation cache
across processes.

**Structural sweeps.** A grid field the config declares a ``float`` is numeric: vmapped.
Any other field (``num_envs``, ``num_minibatches``, ``hidden_sizes``, bools, strings) is
structural: grid points are grouped by their structural values, each group gets its own
compiled program and runs its numeric points x seeds as one batch, and the result covers the
full grid (see :mod:`jaxrl.workflow.sweep.grid`). Leaves whose shapes differ between groups (per-update
metrics when the number of updates differs, parameters of other widths) are padded with NaN /
0 / False to the largest shape, and ``SweepResult.mask`` marks the real entries (see
:mod:`jaxrl.workflow.sweep.result`).

**Divergence.** With a :func:`config_fn` sweep function, each run tracks inside the program
whether any ``*loss*`` metric or parameter became non-finite (:func:`nonfinite`):
``SweepResult.diverged`` ``[*grid, seed]``; ``SweepResult.aggregate`` leaves diverged runs
out unless ``include_diverged=True`` and reports how many in ``Aggregate.num_diverged``.
:class:`SegmentedSweep` reports the per-update flag as the metric ``"nonfinite"``.

Typical use with a learner's config::

    fn = config_fn(lambda cfg: make_train(cfg, env, params), base_config)
    result = run_sweep(fn, grid={"alpha": [0.1, 0.5], "epsilon": [0.05, 0.1]}, num_seeds=100)
    result.values["episode_returns"]  # [2, 2, 100, E]  axes ("alpha", "epsilon", "seed", ...)
    summary = result.aggregate(lambda out: out.episode_returns[..., -100:].mean(-1))
    result.select(alpha=0.5, epsilon=0.1)  # exact match on every field, else ValueError

:class:`SegmentedSweep` runs the same batch as a carry, ``K`` updates per jitted call (for
checkpoints, resume and progress reporting; ``jaxrl train`` is built on it)::

    seg = SegmentedSweep(make_trainer, base_config, grid, num_seeds=100)
    inputs = seg.inputs(chunk=0)
    carry = seg.init(inputs)
    carry, metrics = seg.run(carry, inputs, start=0, length=50)  # metrics [chunk_size, 50]
"""

from jaxrl.workflow.sweep.grid import (
    SweepPlan,
    is_numeric_field,
    normalize_grid,
    points,
    structural_fields,
    validate_grid,
)
from jaxrl.workflow.sweep.result import ChunkOutput, SweepResult, assemble, to_host
from jaxrl.workflow.sweep.run import (
    BATCH_AXIS,
    ChunkInputs,
    ConfigFn,
    SweepFn,
    batch_sharding,
    chunk_inputs,
    config_fn,
    make_batched,
    nonfinite,
    plan_sweep,
    put_global,
    run_chunk,
    run_sweep,
    train_flagged,
)
from jaxrl.workflow.sweep.segmented import NONFINITE, ProgressFn, SegmentedSweep

__all__ = [
    "BATCH_AXIS",
    "NONFINITE",
    "ChunkInputs",
    "ChunkOutput",
    "ConfigFn",
    "ProgressFn",
    "SegmentedSweep",
    "SweepFn",
    "SweepPlan",
    "SweepResult",
    "assemble",
    "batch_sharding",
    "chunk_inputs",
    "config_fn",
    "make_batched",
    "is_numeric_field",
    "nonfinite",
    "normalize_grid",
    "plan_sweep",
    "points",
    "put_global",
    "run_chunk",
    "run_sweep",
    "structural_fields",
    "to_host",
    "train_flagged",
    "validate_grid",
]
