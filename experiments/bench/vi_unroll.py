"""Section ``vi_unroll``: one large dense MDP against NumPy, rerun with ``unroll``.

One large dense Garnet (S = 8,192, A = 4, b = 8: P is 1 GiB in float32): milliseconds per
sweep of ``jaxrl.dp.value_iteration(stop="none")`` with ``unroll`` 1 and 16, vs NumPy
(float32 ``P @ v`` on the host, the vectorised way); target >= 50x. Both are memory-bound,
so the measured bandwidths (bytes of ``P`` read per second) are reported next to the ratio:
the ratio cannot exceed device / host memory bandwidth. (The other DP target rerun with
``unroll``, one sparse S = 4,096 MDP against its dense form, is part of
:mod:`experiments.bench.dp_solvers`.)

Sweeps are timed as ``sweeps`` backups in one call (median of 3, compile excluded).
"""

from __future__ import annotations

import time

import jax
import numpy as np

from envs.tabular import garnet
from experiments.bench.common import SectionArgs, median_time, section_main, target
from jaxrl import dp

FULL = dict(dense_S=8192, A=4, b=8, sweeps=200, unrolls=(1, 16), numpy_sweeps=5)
QUICK = dict(dense_S=128, A=2, b=4, sweeps=8, unrolls=(1, 4), numpy_sweeps=2)


def per_sweep_ms(model, sweeps: int, unroll: int) -> float:
    solve = jax.jit(
        lambda m: (
            dp.value_iteration(m, tol=0.0, max_iters=sweeps, stop="none", unroll=unroll).values
        )
    )
    jax.block_until_ready(solve(model))  # compile + warm-up
    seconds, _ = median_time(lambda: solve(model), 3)
    return 1e3 * seconds / sweeps


def numpy_per_sweep_ms(P: np.ndarray, R: np.ndarray, gamma: float, sweeps: int) -> float:
    """Vectorised NumPy VI: ``q = r + gamma P v`` ([S, A, S] @ [S]), ``v = max_a q``."""
    S, A, _ = P.shape
    flat, r = P.reshape(S * A, S), (P * R).sum(-1).reshape(S * A)
    v = np.zeros(S, np.float32)
    t0 = time.perf_counter()
    for _ in range(sweeps):
        v = (r + gamma * (flat @ v)).reshape(S, A).max(1)
    return 1e3 * (time.perf_counter() - t0) / sweeps


def run(args: SectionArgs) -> dict:
    c = QUICK if args.quick else FULL
    key = jax.random.key(0)
    big = garnet(key, c["dense_S"], c["A"], c["b"])
    p_bytes = 4 * c["A"] * c["dense_S"] ** 2
    large = {"S": c["dense_S"], "A": c["A"], "P_bytes": p_bytes}
    large["jaxrl_ms_by_unroll"] = {u: per_sweep_ms(big, c["sweeps"], u) for u in c["unrolls"]}
    large["jaxrl_ms"] = min(large["jaxrl_ms_by_unroll"].values())
    P, R = np.asarray(big.P, np.float32), np.asarray(big.R, np.float32)
    gamma = float(big.gamma)
    del big
    large["numpy_ms"] = numpy_per_sweep_ms(P, R, gamma, c["numpy_sweeps"])
    large["speedup_vs_numpy"] = large["numpy_ms"] / large["jaxrl_ms"]
    large["device_GBps"] = p_bytes / large["jaxrl_ms"] / 1e6
    large["host_GBps"] = p_bytes / large["numpy_ms"] / 1e6
    large["bandwidth_ratio"] = large["device_GBps"] / large["host_GBps"]
    print(large, flush=True)
    return {
        "sizes": c,
        "large_dense": large,
        "targets": {
            "dp_large_dense_numpy": target(
                f"single dense S={c['dense_S']} MDP vs NumPy (per sweep)",
                ">= 50x",
                large["speedup_vs_numpy"],
                large["speedup_vs_numpy"] >= 50,
                bandwidth_note=f"device {large['device_GBps']:.0f} GB/s vs host "
                f"{large['host_GBps']:.0f} GB/s",
            ),
        },
    }


if __name__ == "__main__":
    section_main("vi_unroll", run)
