"""Batched dense value-iteration sweeps against the device's memory bandwidth, NumPy and
pymdptoolbox (what ``make bench`` runs).

    python -m experiments.bench.vi_batch --out DIR [--quick]

Float32 on the device (NumPy float32 and pymdptoolbox float64 on the host CPU):

1. **Copy bandwidth** of the device: the best of a jitted ``x + 1`` / ``rows * 2`` over a large
   array (bytes read + written per second), and of a ``sum`` / row sums (bytes read per second;
   a sweep mostly reads ``P``, so this is its roofline).
2. **Dense sweeps**: ``B`` Garnet MDPs (``S`` states, ``A`` actions) solved in one XLA program
   for a fixed number of sweeps. ``jaxrl`` is ``jit(vmap(value_iteration(stop="none")))``, the
   library as users call it (stop statistics and greedy policy included); ``einsum`` /
   ``reduce`` are bare ``fori_loop`` sweeps ``v <- max_a(r + gamma P v)`` written as a batched
   matvec or as multiply + sum over the contiguous ``s'`` axis. Bandwidth = bytes of ``P``
   (``4 B S A S``) per sweep / time per sweep; ``%copy`` compares it with part 1.
   NumPy: the same sweep as a batched ``matmul``; pymdptoolbox (when installed):
   ``ValueIteration.run`` with its stopping disabled (measured on a few of the ``B`` MDPs,
   scaled to ``B``).

:data:`FULL` sizes run on an accelerator, :data:`QUICK` ones with ``--quick`` or on a CPU.
Sparse models, one large dense MDP and the time to an epsilon-optimal policy are the GPU
report's sections :mod:`experiments.bench.dp_solvers` and :mod:`experiments.bench.vi_unroll`.
Writes ``DIR/vi_batch.json`` and ``DIR/vi_batch.png``.
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from envs import tabular as T
from experiments.bench import common
from experiments.bench.common import SectionArgs, have, section_main
from jaxrl import dp

NAME = "vi_batch"
HIGHEST = jax.lax.Precision.HIGHEST
QUICK = dict(
    copy_mb=64,
    dense=((1, 256, 4), (16, 128, 4), (256, 64, 4), (1000, 50, 4)),
    target_bytes=2e9,
    numpy_seconds=0.5,
    toolbox_max_elems=2**22,
)
FULL = dict(
    copy_mb=2048,
    dense=(
        (1, 1024, 4),
        (1000, 50, 4),
        (1, 4096, 4),
        (64, 512, 4),
        (1024, 128, 4),
        (16, 1024, 4),
        (1, 8192, 4),
        (4, 8192, 4),
    ),
    target_bytes=4e11,
    numpy_seconds=1.0,
    toolbox_max_elems=2**26,
)


def median_time(fn, *args, repeats: int = 5) -> float:
    """Median seconds of ``fn(*args)`` after one compile + warm-up call."""
    jax.block_until_ready(fn(*args))
    return common.median_time(lambda: fn(*args), repeats)[0]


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
    return dict(
        bytes=4 * n,
        variants_GBps=gbps,
        copy_GBps=max(v for k, v in gbps.items() if k.startswith("copy")),
        read_GBps=max(v for k, v in gbps.items() if k.startswith("read")),
    )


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
    row = dict(
        B=B,
        S=S,
        A=A,
        P_MB=p_bytes / 2**20,
        sweeps=n,
        jaxrl_ms=1e3 * t_lib,
        jaxrl_sweeps_per_s=1 / t_lib,
        jaxrl_GBps=p_bytes / t_lib / 1e9,
    )
    row["jaxrl_pct_copy"] = 100 * row["jaxrl_GBps"] / copy["copy_GBps"]
    row["jaxrl_pct_read"] = 100 * row["jaxrl_GBps"] / copy["read_GBps"]
    for kernel in ("einsum", "reduce"):
        t = median_time(raw_sweeps, mdps.P, r, mdps.gamma, n, kernel) / n
        row[f"{kernel}_ms"] = 1e3 * t
        row[f"{kernel}_GBps"] = p_bytes / t / 1e9
    P_np, r_np, g_np = np.asarray(mdps.P), np.asarray(r), np.asarray(mdps.gamma)
    t_np, n_np, v_np = numpy_sweep_time(P_np, r_np, g_np, preset["numpy_seconds"])
    v_jax = np.asarray(library_sweeps(mdps, n_np))
    row.update(
        numpy_ms=1e3 * t_np,
        numpy_sweeps=n_np,
        speedup_vs_numpy=t_np / t_lib,
        max_abs_diff_vs_numpy=float(np.abs(v_jax - v_np).max()),
    )
    row["toolbox_ms"] = row["speedup_vs_toolbox"] = None
    if preset["toolbox_max_elems"] >= S * S * A:
        k = min(B, 2)
        sweeps = max(2, min(50, n_np))
        t1 = np.mean([toolbox_sweep_time(P_np[i], r_np[i], gamma, sweeps) for i in range(k)])
        row.update(toolbox_ms=1e3 * t1 * B, toolbox_mdps_timed=k, speedup_vs_toolbox=t1 * B / t_lib)
    return row


def run(args: SectionArgs) -> dict:
    quick = args.quick or jax.default_backend() == "cpu"
    preset = dict(QUICK if quick else FULL)
    if not have("mdptoolbox"):
        print("pymdptoolbox not importable: its columns are skipped")
        preset["toolbox_max_elems"] = 0
    device = jax.devices()[0].device_kind
    print(f"device: {device} ({jax.default_backend()}), sizes {'quick' if quick else 'full'}")
    copy = copy_bandwidth(preset["copy_mb"])
    print(
        f"copy bandwidth over {copy['bytes'] / 2**20:.0f} MiB (read + write): "
        f"{copy['copy_GBps']:.1f} GB/s; read only: {copy['read_GBps']:.1f} GB/s ("
        + ", ".join(f"{k} {v:.0f}" for k, v in copy["variants_GBps"].items())
        + ")"
    )
    dense = []
    for B, S, A in preset["dense"]:
        dense.append(dense_row(B, S, A, preset, copy))
        print(f"  dense B={B} S={S} A={A}: {dense[-1]['jaxrl_GBps']:.1f} GB/s", flush=True)
    print_table(
        "dense sweeps (ms per sweep of all B MDPs; GB/s of P)",
        dense,
        [
            ("B", "B", 5, "d"),
            ("S", "S", 5, "d"),
            ("A", "A", 2, "d"),
            ("P MiB", "P_MB", 7, ".1f"),
            ("sweeps", "sweeps", 6, "d"),
            ("jaxrl ms", "jaxrl_ms", 9, ".4f"),
            ("sweeps/s", "jaxrl_sweeps_per_s", 9, ".4g"),
            ("GB/s", "jaxrl_GBps", 7, ".1f"),
            ("%copy", "jaxrl_pct_copy", 6, ".0f"),
            ("%read", "jaxrl_pct_read", 6, ".0f"),
            ("einsum", "einsum_GBps", 7, ".1f"),
            ("mul+sum", "reduce_GBps", 7, ".1f"),
            ("numpy ms", "numpy_ms", 9, ".3f"),
            ("x numpy", "speedup_vs_numpy", 8, ".1f"),
            ("mdptb ms", "toolbox_ms", 9, ".3f"),
            ("x mdptb", "speedup_vs_toolbox", 8, ".1f"),
        ],
    )
    save_figure(args.out / f"{NAME}.png", copy, dense, device)
    return {"preset": "quick" if quick else "full", "copy": copy, "dense": dense}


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


def save_figure(path: Path, copy: dict, dense: list[dict], device: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    labels = [f"B={r['B']}\nS={r['S']}" for r in dense]
    x = np.arange(len(dense))
    for i, (key, name) in enumerate(
        (
            ("jaxrl_GBps", "jaxrl VI"),
            ("einsum_GBps", "bare einsum"),
            ("reduce_GBps", "bare mul+sum"),
        )
    ):
        ax.bar(x + (i - 1) * 0.27, [r[key] for r in dense], 0.27, label=name)
    ax.axhline(copy["copy_GBps"], color="k", ls="--", label="copy (best of 2)")
    ax.axhline(copy["read_GBps"], color="gray", ls=":", label="read only (best of 2)")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("GB/s of P read per sweep")
    ax.set_title(f"dense value-iteration sweeps, A=4 ({device})", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


__all__ = ["FULL", "QUICK", "copy_bandwidth", "dense_row", "run"]

if __name__ == "__main__":
    section_main(NAME, run)
