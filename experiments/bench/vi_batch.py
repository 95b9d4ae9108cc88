"""Value-iteration throughput: batched dense sweeps vs copy bandwidth, NumPy and pymdptoolbox;
dense vs sparse; a 10^6-state sparse MDP; time to an epsilon-optimal policy (VI vs MPI).

    python -m experiments.bench.vi_batch --quick   # CPU smoke run, 1-2 min
    python -m experiments.bench.vi_batch --gpu     # the GPU preset (< 4 min on an H100)

Sections 1-4 run in float32 on the device (NumPy float32 and pymdptoolbox float64 on the host
CPU); section 5 in float64:

1. **Copy bandwidth** of the device: the best of a jitted ``x + 1`` / ``rows * 2`` over a large
   array (bytes read + written per second), and of a ``sum`` / row sums (bytes read per second;
   a sweep mostly reads ``P``, so this is its roofline).
2. **Dense sweeps**: ``B`` Garnet MDPs (``S`` states, ``A`` actions) solved in one XLA program
   for a fixed number of sweeps. ``jaxrl`` is ``jit(vmap(value_iteration(stop="none")))``, the
   library as users call it (stop statistics and greedy policy included); ``einsum`` /
   ``reduce`` are bare ``fori_loop`` sweeps ``v <- max_a(r + gamma P v)`` written as a batched
   matvec or as multiply + sum over the contiguous ``s'`` axis. Bandwidth = bytes of ``P``
   (``4 B S A S``) per sweep / time per sweep; ``%copy`` compares it with section 1.
   NumPy: the same sweep as a batched ``matmul``; pymdptoolbox: ``ValueIteration.run`` with
   its stopping disabled (measured on a few of the ``B`` MDPs, scaled to ``B``).
3. **Dense vs sparse** (``S >= 4096``, branching ``b <= 8``): the same MDPs as
   :class:`TabularMDP` and :class:`SparseMDP` (``K = b``), library sweeps.
4. **Sparse S = 10^6** (``--gpu``; 10^5 with ``--quick``): a Garnet that could not be stored
   densely (``S^2 A`` floats = 16 TB), sweeps and value iteration to convergence.
5. **Time to an epsilon-optimal policy** (``eps = 1e-3 / (1 - gamma)``) at gamma 0.99 / 0.999
   on a fast-mixing Garnet and a slow-mixing open grid: value iteration and modified policy
   iteration with ``stop="span"`` (the greedy policy is provably within ``eps`` of optimal),
   and pymdptoolbox's ``ValueIteration`` (the same span rule, its own stopping) on the host;
   the returned policies are evaluated exactly and their true gap ``max(v* - v_pi)`` shown.

Results: ``results/bench_value_iteration/results.json`` and ``bench_value_iteration.png``.
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from envs import tabular as T
from jaxrl import dp

HIGHEST = jax.lax.Precision.HIGHEST

PRESETS = {
    "quick": dict(
        copy_mb=64,
        dense=[(1, 256, 4), (16, 128, 4), (256, 64, 4), (1000, 50, 4)],
        dense_vs_sparse=[(1, 2048, 4, 8)],
        big_sparse=(100_000, 4, 8),
        eps_problems=(("garnet", 256), ("grid", 12)),
        toolbox_budget_s=10.0,
        gammas=(0.99, 0.999),
        mpi_m=(4, 16),
        target_bytes=2e9,
        numpy_seconds=0.5,
        toolbox_max_elems=2**22,
    ),
    "gpu": dict(
        copy_mb=2048,
        dense=[(1, 1024, 4), (1000, 50, 4), (1, 4096, 4), (64, 512, 4), (1024, 128, 4),
               (16, 1024, 4), (1, 8192, 4), (4, 8192, 4)],
        dense_vs_sparse=[(1, 4096, 4, 8), (16, 4096, 4, 8), (1, 8192, 4, 4)],
        big_sparse=(1_000_000, 4, 8),
        eps_problems=(("garnet", 2048), ("grid", 48)),
        toolbox_budget_s=20.0,
        gammas=(0.99, 0.999),
        mpi_m=(4, 16, 64),
        target_bytes=4e11,
        numpy_seconds=1.0,
        toolbox_max_elems=2**26,
    ),
}  # fmt: skip


def median_time(fn, *args, repeats: int = 5) -> float:
    jax.block_until_ready(fn(*args))  # compile + warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


# --- 1. copy bandwidth -----------------------------------------------------------------------


def copy_bandwidth(megabytes: int) -> dict:
    """Best of a few spellings of a copy (bytes read + written per second) and of a read."""
    n = megabytes * 2**20 // 4 // 4096 * 4096
    x = jnp.arange(n, dtype=jnp.float32)
    rows = x.reshape(-1, 4096)
    variants = {
        "copy: x + 1": (jax.jit(lambda x: x + 1.0), x, 8 * n),
        "copy: rows * 2": (jax.jit(lambda r: r * 2.0), rows, 8 * n),
        "read: sum(x)": (jax.jit(jnp.sum), x, 4 * n),
        "read: rows.sum(1)": (jax.jit(lambda r: jnp.sum(r, axis=1)), rows, 4 * n),
    }
    gbps = {
        k: nbytes / median_time(f, arg, repeats=10) / 1e9
        for k, (f, arg, nbytes) in variants.items()
    }
    return dict(bytes=4 * n, variants_GBps=gbps,
                copy_GBps=max(v for k, v in gbps.items() if k.startswith("copy")),
                read_GBps=max(v for k, v in gbps.items() if k.startswith("read")))  # fmt: skip


# --- 2. dense sweeps -------------------------------------------------------------------------


def garnets(B: int, S: int, A: int, b: int, gamma: float, seed: int = 0):
    keys = jax.random.split(jax.random.key(seed), B)
    return jax.vmap(lambda k: T.garnet(k, S, A, b, gamma))(keys)


@partial(jax.jit, static_argnames="n")
def library_sweeps(mdps, n: int):
    return jax.vmap(lambda m: dp.value_iteration(m, max_iters=n, stop="none").values)(mdps)


@partial(jax.jit, static_argnames=("n", "kernel"))
def raw_sweeps(P, r, gamma, n: int, kernel: str):
    """``n`` sweeps ``v <- max_a(r + gamma P v)`` on ``P [B, S, A, S]`` (no stop logic)."""

    def sweep(_, v):
        if kernel == "einsum":
            pv = jnp.einsum("bsat,bt->bsa", P, v, precision=HIGHEST)
        else:
            pv = jnp.sum(P * v[:, None, None, :], axis=-1)
        return jnp.max(r + gamma[:, None, None] * pv, axis=-1)

    v0 = jnp.zeros(P.shape[:2], P.dtype)
    return jax.lax.fori_loop(0, n, sweep, v0, unroll=4)


def numpy_sweep_time(P: np.ndarray, r: np.ndarray, gamma: np.ndarray, seconds: float):
    """Per-sweep seconds of a vectorized NumPy VI (batched matmul), and the values after it."""
    B, S, A, _ = P.shape
    P2 = P.reshape(B, S * A, S)
    v = np.zeros((B, S), P.dtype)
    n, t0 = 0, time.perf_counter()
    while True:
        q = r + gamma[:, None, None] * np.matmul(P2, v[:, :, None]).reshape(B, S, A)
        v = q.max(-1)
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed > seconds and n >= 2:
            return elapsed / n, n, v


def toolbox_P(P: np.ndarray) -> np.ndarray:
    """``[S, A, S]`` float32 -> pymdptoolbox's ``[A, S, S]`` float64, rows re-normalised to pass
    its stochasticity check (tolerance ~1e-15)."""
    P = np.transpose(np.asarray(P, np.float64), (1, 0, 2))
    return np.ascontiguousarray(P / P.sum(-1, keepdims=True))


def toolbox_sweep_time(P: np.ndarray, r: np.ndarray, gamma: float, sweeps: int, convert=True):
    """Per-sweep seconds of pymdptoolbox ``ValueIteration`` (stopping disabled) on one MDP."""
    import mdptoolbox.mdp

    P = toolbox_P(P) if convert else P
    vi = mdptoolbox.mdp.ValueIteration(P, r.astype(np.float64), gamma, epsilon=1e-3)
    vi.max_iter, vi.thresh = sweeps, -1.0  # exactly `sweeps` sweeps, no early stop
    t0 = time.perf_counter()
    vi.run()
    return (time.perf_counter() - t0) / sweeps


def dense_row(B: int, S: int, A: int, preset: dict, copy: dict) -> dict:
    gamma = 0.99
    mdps = jax.block_until_ready(garnets(B, S, A, min(8, S), gamma))
    p_bytes = 4 * B * S * A * S
    n = int(np.clip(preset["target_bytes"] / p_bytes, 10, 5000))
    t_lib = median_time(library_sweeps, mdps, n) / n
    r = jax.vmap(lambda m: m.expected_reward())(mdps)
    row = dict(B=B, S=S, A=A, P_MB=p_bytes / 2**20, sweeps=n, jaxrl_ms=1e3 * t_lib,
               jaxrl_sweeps_per_s=1 / t_lib, jaxrl_GBps=p_bytes / t_lib / 1e9)  # fmt: skip
    row["jaxrl_pct_copy"] = 100 * row["jaxrl_GBps"] / copy["copy_GBps"]
    row["jaxrl_pct_read"] = 100 * row["jaxrl_GBps"] / copy["read_GBps"]
    for kernel in ("einsum", "reduce"):
        t = median_time(raw_sweeps, mdps.P, r, mdps.gamma, n, kernel) / n
        row[f"{kernel}_ms"] = 1e3 * t
        row[f"{kernel}_GBps"] = p_bytes / t / 1e9
    P_np, r_np, g_np = np.asarray(mdps.P), np.asarray(r), np.asarray(mdps.gamma)
    t_np, n_np, v_np = numpy_sweep_time(P_np, r_np, g_np, preset["numpy_seconds"])
    v_jax = np.asarray(library_sweeps(mdps, n_np))
    row.update(numpy_ms=1e3 * t_np, numpy_sweeps=n_np, speedup_vs_numpy=t_np / t_lib,
               max_abs_diff_vs_numpy=float(np.abs(v_jax - v_np).max()))  # fmt: skip
    row["toolbox_ms"] = row["speedup_vs_toolbox"] = None
    if preset["toolbox_max_elems"] >= S * S * A:
        k = min(B, 2)
        sweeps = max(2, min(50, n_np))
        t1 = np.mean([toolbox_sweep_time(P_np[i], r_np[i], gamma, sweeps) for i in range(k)])
        row.update(toolbox_ms=1e3 * t1 * B, toolbox_mdps_timed=k,
                   speedup_vs_toolbox=t1 * B / t_lib)  # fmt: skip
    return row


# --- 3./4. sparse ----------------------------------------------------------------------------


def sparse_garnets(B: int, S: int, A: int, b: int, gamma: float, seed: int = 0):
    keys = jax.random.split(jax.random.key(seed), B)
    return jax.vmap(lambda k: T.garnet_sparse(k, S, A, b, gamma))(keys)


def dense_vs_sparse_row(B: int, S: int, A: int, b: int, preset: dict) -> dict:
    gamma = 0.99
    sparse = jax.block_until_ready(sparse_garnets(B, S, A, b, gamma))
    dense_bytes = 4 * B * S * A * S
    sparse_bytes = 8 * B * S * A * b  # int32 index + float32 probability per successor
    n = int(np.clip(preset["target_bytes"] / dense_bytes, 10, 2000))
    t_sparse = median_time(library_sweeps, sparse, n) / n
    dense = jax.block_until_ready(garnets(B, S, A, b, gamma))  # same keys -> the same MDPs
    t_dense = median_time(library_sweeps, dense, n) / n
    same = float(jnp.max(jnp.abs(library_sweeps(dense, 50) - library_sweeps(sparse, 50))))
    return dict(B=B, S=S, A=A, b=b, sweeps=n, dense_ms=1e3 * t_dense, sparse_ms=1e3 * t_sparse,
                speedup=t_dense / t_sparse, dense_MB=dense_bytes / 2**20,
                sparse_MB=sparse_bytes / 2**20, sparse_GBps=sparse_bytes / t_sparse / 1e9,
                max_abs_diff_after_50_sweeps=same)  # fmt: skip


def big_sparse(S: int, A: int, b: int) -> dict:
    gamma = 0.9
    t0 = time.perf_counter()
    mdp = jax.block_until_ready(T.garnet_sparse(jax.random.key(1), S, A, b, gamma))
    t_build = time.perf_counter() - t0
    n = 100
    sweeps = jax.jit(lambda m: dp.value_iteration(m, max_iters=n, stop="none").values)
    t_sweep = median_time(sweeps, mdp, repeats=3) / n
    solve = jax.jit(lambda m: dp.value_iteration(m, tol=1e-4))
    t_solve = median_time(solve, mdp, repeats=3)
    res = solve(mdp)
    sparse_bytes = 8 * S * A * b
    return dict(S=S, A=A, b=b, gamma=gamma, build_s=t_build, model_MB=12 * S * A * b / 2**20,
                dense_would_need_TB=4 * S * A * S / 1e12, sweep_ms=1e3 * t_sweep,
                sweep_GBps=sparse_bytes / t_sweep / 1e9, vi_tol=1e-4, vi_s=t_solve,
                vi_iterations=int(res.iterations), vi_converged=bool(res.converged),
                vi_delta=float(res.delta))  # fmt: skip


# --- 5. time to an epsilon-optimal policy ----------------------------------------------------


def eps_problem(kind: str, size: int, gamma: float):
    """A fast-mixing Garnet(size, 4, 4) or a slow-mixing ``size x size`` open grid (slip 0.2,
    reward 1 for entering the centre cell, continuing), both with rewards in [0, 1]."""
    if kind == "garnet":
        return T.garnet(jax.random.key(2), size, 4, 4, gamma)
    rows = ["." * size] * size
    mid = size // 2
    rows[mid] = rows[mid][:mid] + "G" + rows[mid][mid + 1 :]
    return T.gridworld(rows, rewards={"G": 1.0}, slip=0.2, gamma=gamma)


def true_gaps(mdp, policies: list) -> list[float]:
    """``max_s v*(s) - v_pi(s)`` (policy iteration + exact evaluation)."""
    v_star = dp.policy_iteration(mdp).values
    return [float(jnp.max(v_star - dp.policy_evaluation_exact(mdp, pi))) for pi in policies]


def time_to_eps(kind: str, size: int, gamma: float, mpi_ms, toolbox: bool, budget_s: float):
    """Float64 throughout: in float32 a span of ``eps (1 - gamma) / gamma = 1e-3`` is only ~20
    ulps of values near ``1 / (1 - gamma)``, too close to rounding noise to certify."""
    with jax.enable_x64(True):
        return _time_to_eps(kind, size, gamma, mpi_ms, toolbox, budget_s)


def _time_to_eps(kind: str, size: int, gamma: float, mpi_ms, toolbox: bool, budget_s: float):
    mdp = jax.block_until_ready(eps_problem(kind, size, gamma))
    eps = 1e-3 / (1 - gamma)  # 0.1% of the largest possible value (rewards in [0, 1])
    rows, policies = [], []
    base = dict(problem=kind, S=mdp.num_states, A=mdp.num_actions, gamma=gamma, eps=eps)

    def run(method, fn, sweeps_per_backup):
        t = median_time(fn, mdp, repeats=3)
        r = fn(mdp)
        it = int(r.iterations)
        policies.append(r.policy)
        rows.append(dict(base, method=method, seconds=t, optimality_backups=it,
                         sweeps=1 + (it - 1) * sweeps_per_backup, converged=bool(r.converged),
                         error_bound=float(r.error_bound)))  # fmt: skip

    run("value_iteration", jax.jit(lambda m: dp.value_iteration(m, tol=eps, stop="span")), 1)
    for k in mpi_ms:
        f = jax.jit(lambda x, k=k: dp.modified_policy_iteration(x, m=k, tol=eps, stop="span"))
        run(f"mpi(m={k})", f, k)
    if toolbox:  # the same span rule, float64 on the host
        import mdptoolbox.mdp

        P, r = toolbox_P(np.asarray(mdp.P)), np.asarray(mdp.expected_reward(), np.float64)
        vi = mdptoolbox.mdp.ValueIteration(P, r, gamma, epsilon=eps)
        vi.max_iter = 10**7  # its own a-priori bound (Puterman Thm 6.6.6) can stop it early
        expected = rows[0]["optimality_backups"] * toolbox_sweep_time(P, r, gamma, 3, False)
        row = dict(base, method="pymdptoolbox ValueIteration", error_bound=None)
        if expected <= budget_s:
            t0 = time.perf_counter()
            vi.run()
            row.update(seconds=time.perf_counter() - t0, optimality_backups=vi.iter,
                       sweeps=vi.iter, converged=True)  # fmt: skip
            policies.append(jnp.asarray(vi.policy, jnp.int32))
        else:  # too slow to run here: per-sweep time x our VI's sweep count (same criterion)
            row.update(seconds=expected, optimality_backups=rows[0]["optimality_backups"],
                       sweeps=rows[0]["sweeps"], converged=None, extrapolated=True)  # fmt: skip
        rows.append(row)
    for row, gap in zip(rows, true_gaps(mdp, policies), strict=False):
        row["true_gap"] = gap
    return rows


# --- report ----------------------------------------------------------------------------------


def _cell(x, spec: str) -> str:
    if x is None:
        return "-"
    return format(x, spec) if spec else str(x)


def print_table(title: str, rows: list[dict], cols: list[tuple[str, str, int, str]]) -> None:
    """``cols``: ``(header, key, width, format spec)``."""
    print(f"\n== {title}")
    print(" ".join(f"{h:>{w}}" for h, _, w, _ in cols))
    for r in rows:
        print(" ".join(f"{_cell(r.get(k), s):>{w}}" for _, k, w, s in cols))


def save_figure(path: Path, copy: dict, dense: list[dict], eps_rows: list[dict], device: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    labels = [f"B={r['B']}\nS={r['S']}" for r in dense]
    x = np.arange(len(dense))
    for i, (key, name) in enumerate((("jaxrl_GBps", "jaxrl VI"), ("einsum_GBps", "bare einsum"),
                                     ("reduce_GBps", "bare mul+sum"))):  # fmt: skip
        ax1.bar(x + (i - 1) * 0.27, [r[key] for r in dense], 0.27, label=name)
    ax1.axhline(copy["copy_GBps"], color="k", ls="--", label="copy (best of 2)")
    ax1.axhline(copy["read_GBps"], color="gray", ls=":", label="read only (best of 2)")
    ax1.set_xticks(x, labels, fontsize=7)
    ax1.set_ylabel("GB/s of P read per sweep")
    ax1.set_title(f"dense value-iteration sweeps, A=4 ({device})", fontsize=9)
    ax1.legend(fontsize=7)
    methods = list(dict.fromkeys(r["method"] for r in eps_rows))
    groups = list(dict.fromkeys((r["problem"], r["S"], r["gamma"]) for r in eps_rows))
    w = 0.8 / max(1, len(methods))
    for i, m in enumerate(methods):
        by_group = {(r["problem"], r["S"], r["gamma"]): r["seconds"]
                    for r in eps_rows if r["method"] == m}  # fmt: skip
        ts = [by_group.get(grp, np.nan) for grp in groups]
        ax2.bar(np.arange(len(groups)) + (i - (len(methods) - 1) / 2) * w, ts, w, label=m)
    ax2.set_yscale("log")
    ax2.set_xticks(np.arange(len(groups)), [f"{k} S={n}\ngamma={g}" for k, n, g in groups],
                   fontsize=7)  # fmt: skip
    ax2.set_ylabel("seconds to an eps-optimal policy")
    ax2.set_title("time to a provably eps-optimal policy, eps = 1e-3/(1-gamma)", fontsize=9)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small CPU sizes")
    g.add_argument("--gpu", action="store_true", help="the GPU preset")
    p.add_argument("--out", default="results/bench_value_iteration")
    p.add_argument("--no-toolbox", action="store_true", help="skip pymdptoolbox")
    p.add_argument("--sections", nargs="*", default=["copy", "dense", "sparse", "big", "eps"])
    args = p.parse_args(argv)
    name = "gpu" if args.gpu or (not args.quick and jax.default_backend() == "gpu") else "quick"
    preset = PRESETS[name]
    toolbox = not args.no_toolbox
    if toolbox:
        try:
            import mdptoolbox.mdp  # noqa: F401
        except ImportError:
            print("pymdptoolbox not importable: its columns are skipped")
            toolbox = False
    if not toolbox:
        preset = dict(preset, toolbox_max_elems=0)
    device = jax.devices()[0].device_kind
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    print(f"device: {device} ({jax.default_backend()}), jax {jax.__version__}, preset {name}")
    res = dict(device=device, backend=jax.default_backend(), jax=jax.__version__, preset=name)

    copy = copy_bandwidth(preset["copy_mb"])
    res["copy"] = copy
    print(f"copy bandwidth over {copy['bytes'] / 2**20:.0f} MiB (read + write): "
          f"{copy['copy_GBps']:.1f} GB/s; read only: {copy['read_GBps']:.1f} GB/s ("
          + ", ".join(f"{k} {v:.0f}" for k, v in copy["variants_GBps"].items()) + ")")  # fmt: skip

    dense = []
    if "dense" in args.sections:
        for B, S, A in preset["dense"]:
            dense.append(dense_row(B, S, A, preset, copy))
            print(f"  dense B={B} S={S} A={A}: {dense[-1]['jaxrl_GBps']:.1f} GB/s", flush=True)
        print_table("dense sweeps (ms per sweep of all B MDPs; GB/s of P)", dense, [
            ("B", "B", 5, "d"), ("S", "S", 5, "d"), ("A", "A", 2, "d"), ("P MiB", "P_MB", 7, ".1f"),
            ("sweeps", "sweeps", 6, "d"), ("jaxrl ms", "jaxrl_ms", 9, ".4f"),
            ("sweeps/s", "jaxrl_sweeps_per_s", 9, ".4g"), ("GB/s", "jaxrl_GBps", 7, ".1f"),
            ("%copy", "jaxrl_pct_copy", 6, ".0f"), ("%read", "jaxrl_pct_read", 6, ".0f"),
            ("einsum", "einsum_GBps", 7, ".1f"),
            ("mul+sum", "reduce_GBps", 7, ".1f"), ("numpy ms", "numpy_ms", 9, ".3f"),
            ("x numpy", "speedup_vs_numpy", 8, ".1f"), ("mdptb ms", "toolbox_ms", 9, ".3f"),
            ("x mdptb", "speedup_vs_toolbox", 8, ".1f")])  # fmt: skip
    res["dense"] = dense

    if "sparse" in args.sections:
        rows = [dense_vs_sparse_row(*cfg, preset) for cfg in preset["dense_vs_sparse"]]
        print_table("dense vs sparse (library sweeps, ms per sweep)", rows, [
            ("B", "B", 4, "d"), ("S", "S", 6, "d"), ("A", "A", 2, "d"), ("b", "b", 2, "d"),
            ("dense MiB", "dense_MB", 9, ".1f"), ("sparse MiB", "sparse_MB", 10, ".2f"),
            ("dense ms", "dense_ms", 9, ".4f"), ("sparse ms", "sparse_ms", 9, ".4f"),
            ("speedup", "speedup", 8, ".1f"),
            ("max|dv|", "max_abs_diff_after_50_sweeps", 8, ".1e")])  # fmt: skip
        res["dense_vs_sparse"] = rows

    if "big" in args.sections:
        big = big_sparse(*preset["big_sparse"])
        print(f"\n== sparse Garnet S={big['S']:,} A={big['A']} b={big['b']} (dense would need "
              f"{big['dense_would_need_TB']:.3g} TB): model {big['model_MB']:.0f} MiB built in "
              f"{big['build_s']:.2f} s; {big['sweep_ms']:.3f} ms/sweep "
              f"({big['sweep_GBps']:.1f} GB/s of index+prob); VI to tol {big['vi_tol']:g}: "
              f"{big['vi_s']:.3f} s, {big['vi_iterations']} sweeps, converged "
              f"{big['vi_converged']}")  # fmt: skip
        res["big_sparse"] = big

    eps_rows = []
    if "eps" in args.sections:
        for kind, size in preset["eps_problems"]:
            for gamma in preset["gammas"]:
                eps_rows += time_to_eps(kind, size, gamma, preset["mpi_m"], toolbox,
                                        preset["toolbox_budget_s"])  # fmt: skip
        print_table("time to an eps-optimal policy (stop='span'; true gap by exact evaluation)",
                    eps_rows, [
            ("problem", "problem", 7, ""), ("S", "S", 5, "d"), ("gamma", "gamma", 6, ".4g"),
            ("eps", "eps", 6, ".3g"), ("method", "method", 28, ""),
            ("seconds", "seconds", 9, ".4f"), ("backups", "optimality_backups", 8, "d"),
            ("sweeps", "sweeps", 7, "d"), ("bound", "error_bound", 9, ".3g"),
            ("true gap", "true_gap", 9, ".3g"), ("conv", "converged", 5, ""),
            ("extrap.", "extrapolated", 7, "")])  # fmt: skip
    res["time_to_eps"] = eps_rows

    res["wall_s"] = time.perf_counter() - t_start
    (out_dir / "results.json").write_text(json.dumps(res, indent=2))
    save_figure(out_dir / "bench_value_iteration.png", copy, dense, eps_rows, device)
    print(f"\nwrote {out_dir}/results.json and bench_value_iteration.png "
          f"({res['wall_s']:.0f} s)")  # fmt: skip
    return res


if __name__ == "__main__":
    main()
