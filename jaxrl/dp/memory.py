"""Memory estimates for building and solving tabular MDPs, checked against the device.

A too-large problem should fail with a ``ValueError`` that names the sizes, before anything is
allocated, rather than with an XLA out-of-memory trace after minutes of compilation.
:func:`memory_estimate` counts the arrays a model and a solver hold at once;
:func:`check_memory` compares the total with :func:`device_free_bytes`. The solvers of
:mod:`jaxrl.dp` call :func:`check_model_memory` on their input (only problems above
:data:`CHECK_ABOVE_BYTES` query the device); call :func:`check_memory` yourself *before*
building a large model:

    est = dp.memory_estimate(2**24, 4, 8, solver="value_iteration", builder="garnet_sparse")
    dp.check_memory(est)      # ValueError with the estimate and the free memory if too big

Estimates are upper-bound style counts of live arrays (XLA may fuse some temporaries away);
they ignore XLA's own scratch space, hence the ``headroom`` factor of :func:`check_memory`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from envs.tabular import SparseMDP, TabularMDP
from jaxrl.config import check_choice, check_positive_int

SOLVERS = (
    "value_iteration",
    "anchored_value_iteration",
    "anderson_value_iteration",
    "modified_policy_iteration",
    "policy_iteration",
    "inexact_policy_iteration",
    "policy_evaluation",
)
BUILDERS = (None, "garnet_sparse", "open_grid_sparse")
CHECK_ABOVE_BYTES = 256 * 2**20
GiB = 2**30


class MemoryEstimate(NamedTuple):
    """Bytes a problem needs (``batch`` MDPs)."""

    model_bytes: int  # the model's arrays
    build_bytes: int  # peak extra while a builder runs (0 without ``builder``)
    solver_bytes: int  # the solver's loop state and temporaries
    total_bytes: int  # model + max(build, solver): the peak
    description: str  # e.g. "sparse S=16777216 A=4 K=8, value_iteration, float32"


def memory_estimate(
    num_states: int,
    num_actions: int,
    num_successors: int | None = None,
    solver: str = "value_iteration",
    dtype="float32",
    batch: int = 1,
    builder: str | None = None,
    memory: int = 5,
    restart: int = 20,
    evaluation: str | None = None,
    preconditioner: str | None = None,
) -> MemoryEstimate:
    """Estimate the peak memory of building and solving ``batch`` MDPs.

    Args:
      num_states, num_actions: ``S``, ``A``.
      num_successors: ``K`` for a :class:`SparseMDP`; ``None`` for a dense ``[S, A, S]`` model.
      solver: one of :data:`SOLVERS`.
      dtype: float dtype of the model (``"float32"`` or ``"float64"``).
      batch: number of MDPs solved together (``vmap``).
      builder: ``"garnet_sparse"`` / ``"open_grid_sparse"`` to include the builder's peak.
      memory, restart, evaluation: Anderson memory, GMRES restart, policy iteration evaluation
        (default: exact for dense, iterative for sparse) -- as the solvers take them.
      preconditioner: ``"amg"`` adds the AMG hierarchy, its set-up's sorts and the flexible
        GMRES basis to ``inexact_policy_iteration`` (and ``policy_evaluation_amg``).
    """
    for name, v in (("num_states", num_states), ("num_actions", num_actions), ("batch", batch)):
        check_positive_int(name, v)
    if num_successors is not None:
        check_positive_int("num_successors", num_successors)
    check_choice("solver", solver, SOLVERS)
    check_choice("builder", builder, BUILDERS)
    check_choice("preconditioner", preconditioner, (None, "amg"))
    f = np.dtype(dtype).itemsize
    S, A, K = int(num_states), int(num_actions), num_successors
    sparse = K is not None
    vec = S * f
    if sparse:
        model = S * A * K * (4 + 2 * f) + S * (1 + f) + f
        gather = S * A * K * f  # probs * v[next_states] before the sum
        chain = S * K * (4 + f)  # P_pi of a deterministic policy
    else:
        model = 2 * S * A * S * f + S * (1 + f) + f
        gather = 0
        chain = S * S * f
    base = 3 * S * A * f + 10 * vec + gather  # r, q (carry + new), u, v, pi, stop state
    extra = {
        "value_iteration": 0,
        "anchored_value_iteration": vec,
        "anderson_value_iteration": 4 * (memory + 1) * vec,  # (v, Tv) memory, carry + new
        "modified_policy_iteration": chain + 2 * vec,
        "policy_evaluation": chain + 4 * vec,
        "inexact_policy_iteration": chain + (restart + 8) * vec,
    }
    if solver == "policy_iteration":
        exact = (not sparse) if evaluation is None else evaluation == "exact"
        extra["policy_iteration"] = (3 * S * S * f if exact else 0) + chain + 4 * vec
    if preconditioner == "amg":
        extra[solver] += amg_bytes(S, A, K or S, f, restart)
    solver_bytes = batch * (base + extra[solver])
    build = 0
    if builder == "garnet_sparse":
        build = batch * (2 * (K or 1) + 1) * S * A * 4 + batch * S * A * K * f  # bits, temps
    elif builder == "open_grid_sparse":
        build = batch * 2 * S * A * (K or 3) * (4 + f)
    model_bytes = batch * model
    kind = f"sparse S={S} A={A} K={K}" if sparse else f"dense S={S} A={A}"
    desc = f"{batch} x {kind}, {solver}, {np.dtype(dtype).name}"
    total = model_bytes + max(build, solver_bytes)
    return MemoryEstimate(int(model_bytes), int(build), int(solver_bytes), int(total), desc)


def amg_bytes(S: int, A: int, K: int, f: int, restart: int, width: int = 8) -> int:
    """AMG-preconditioned solves (:mod:`jaxrl.dp.multigrid`): the hierarchy (the finest
    level's map of ``S (A K + 1)`` entries, coarse levels of ``<= S / 4`` nodes each), the
    set-up's sort of those entries (about 14 int32 and 3 float arrays of that length live at
    once), one policy's operators and the flexible GMRES basis ``Z [restart, S]``."""
    entries = S * (A * K + 1)
    coarse = S // 3 + 1  # S/4 + S/16 + ... nodes
    hierarchy = entries * 4 + S * 4 + coarse * (width + 1) * 9 * 4
    setup = entries * (14 * 4 + 3 * f)
    operators = entries * f + coarse * (width + 1) * f + 2 * 256**2 * f
    return hierarchy + max(setup, operators + restart * S * f)


def _host_available_bytes() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import os

    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def device_free_bytes(device: jax.Device | None = None) -> int:
    """Free memory of ``device`` (default: the first device): ``bytes_limit - bytes_in_use`` of
    an accelerator, the host's ``MemAvailable`` for CPU devices (which report no limit)."""
    device = jax.devices()[0] if device is None else device
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"] - stats.get("bytes_in_use", 0))
    return _host_available_bytes()


def check_memory(
    estimate: MemoryEstimate,
    free_bytes: int | None = None,
    headroom: float = 0.9,
    device: jax.Device | None = None,
) -> None:
    """``ValueError`` (estimate, free memory, device) unless ``total <= headroom * free``."""
    free = device_free_bytes(device) if free_bytes is None else int(free_bytes)
    if estimate.total_bytes > headroom * free:
        dev = jax.devices()[0] if device is None else device
        raise ValueError(
            f"problem does not fit in memory: {estimate.description} needs about "
            f"{estimate.total_bytes / GiB:.2f} GiB (model {estimate.model_bytes / GiB:.2f} GiB, "
            f"builder {estimate.build_bytes / GiB:.2f} GiB, solver "
            f"{estimate.solver_bytes / GiB:.2f} GiB) but {dev.device_kind} has "
            f"{free / GiB:.2f} GiB free ({headroom:.0%} usable); use a sparse model, a smaller "
            "S or batch, or float32"
        )


def check_model_memory(model: TabularMDP | SparseMDP, solver: str, **kwargs) -> None:
    """:func:`check_memory` for a built (unbatched) model and a solver; cheap for small ones."""
    sparse = isinstance(model, SparseMDP)
    K = model.num_successors if sparse else None
    dtype = model.gamma.dtype
    est = memory_estimate(model.num_states, model.num_actions, K, solver, dtype, **kwargs)
    if est.total_bytes > CHECK_ABOVE_BYTES:
        check_memory(est._replace(total_bytes=est.solver_bytes, build_bytes=0))


__all__ = [
    "BUILDERS",
    "amg_bytes",
    "CHECK_ABOVE_BYTES",
    "SOLVERS",
    "MemoryEstimate",
    "check_memory",
    "check_model_memory",
    "device_free_bytes",
    "memory_estimate",
]
