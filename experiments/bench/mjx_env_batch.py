"""Section ``mjx_env_batch``: MJX env steps/s against the batch size, jaxrl's envs vs
brax's, raw and with the training wrappers, on one device.

    python -m experiments.bench.mjx_env_batch --out DIR [--quick]

One row per (env, implementation, raw/wrapped, number of envs) for :data:`BATCHES` envs
(powers of two from 1,024 to 131,072) on Ant and Humanoid, timed as
:mod:`experiments.bench.mjx_env` times its 4,096-env rows (one ``jit(vmap(step))`` call per
env step, zero actions, median of ``repeats`` x ``calls``). A batch that does not fit in the
device's memory is recorded as ``out_of_memory`` and the larger ones of that series are not
tried. The section writes its JSON after every row and continues an unfinished file on its
next run; a row is not started within :data:`ROW_S` seconds of the deadline
(``JAXRL_BENCH_DEADLINE``). The summary names, per series, the peak and the *saturation
point*: the smallest batch reaching 90% of the peak.
"""

from __future__ import annotations

import os
import time
from typing import Any

import jax

from experiments.bench import mjx_env
from experiments.bench.common import (
    DEADLINE_ENV,
    SectionArgs,
    calls_so_far,
    have,
    read_previous,
    resume,
    section_main,
    write_partial,
)

BATCHES = tuple(2**k for k in range(10, 18))  # 1,024 .. 131,072
FULL = dict(envs=("ant", "humanoid"), batches=BATCHES, calls=10, repeats=3)
QUICK = dict(envs=("hopper",), batches=(2,), calls=1, repeats=1)
ROW_S = 40  # expected seconds of one row on one H100 (two compiles and the timing)
SATURATION = 0.9


def _out_of_memory(e: Exception) -> bool:
    return "RESOURCE_EXHAUSTED" in str(e) or "out of memory" in str(e).lower()


def units(c: dict, with_brax: bool) -> list[tuple[str, str, bool, int]]:
    impls = ("jaxrl", "brax") if with_brax else ("jaxrl",)
    return [(env, impl, wrapped, n) for env in c["envs"] for wrapped in (False, True)
            for impl in impls for n in c["batches"]]  # fmt: skip


def _key(r: dict) -> tuple:
    return (r.get("env"), r.get("impl"), r.get("wrapped"), r.get("num_envs"))


def summarize(rows: list[dict]) -> list[dict]:
    """Per (env, impl, wrapped) series: the peak steps/s, its batch and the saturation point."""
    out = []
    for series in sorted({_key(r)[:3] for r in rows}, key=str):
        rs = [r for r in rows if _key(r)[:3] == series and r.get("env_steps_per_s")]
        if not rs:
            continue
        peak = max(rs, key=lambda r: r["env_steps_per_s"])
        sat = min((r for r in rs if r["env_steps_per_s"] >= SATURATION * peak["env_steps_per_s"]),
                  key=lambda r: r["num_envs"])  # fmt: skip
        out.append({"env": series[0], "impl": series[1], "wrapped": series[2],
                    "peak_env_steps_per_s": peak["env_steps_per_s"], "peak_num_envs": peak["num_envs"],
                    "saturation_num_envs": sat["num_envs"]})  # fmt: skip
    return out


def run(args: SectionArgs) -> dict:
    c = QUICK if args.quick else FULL
    with_brax = have("brax")
    path = args.out / "mjx_env_batch.json"
    previous = read_previous(path)
    planned = units(c, with_brax)
    rows, todo = resume(previous, args.quick, lambda r: _key(r) in planned, _key, planned)
    calls = calls_so_far(previous, bool(rows))
    deadline = float(os.environ.get(DEADLINE_ENV) or "inf")
    full = {k[:3] for k in map(_key, rows) if any(r.get("out_of_memory") for r in rows
                                                  if _key(r) == k)}  # fmt: skip
    device, stopped = jax.devices()[0].device_kind, False
    for env, impl, wrapped, n in todo:
        if (env, impl, wrapped) in full:  # a smaller batch of the series did not fit
            continue
        if not args.quick and deadline - time.time() < ROW_S:
            stopped = True
            break
        bench = mjx_env.bench_ours if impl == "jaxrl" else mjx_env.bench_brax
        row: dict[str, Any] = {"env": env, "impl": impl, "wrapped": wrapped, "num_envs": n,
                               "device": device}  # fmt: skip
        try:
            r = bench(env, n, c["calls"], c["repeats"], wrapped)
            row.update(r, env_steps_per_s=n / r["step_s"])
        except Exception as e:  # noqa: BLE001 - out of memory is a result; the rest is not
            if not _out_of_memory(e):
                raise
            row["out_of_memory"] = True
            full.add((env, impl, wrapped))
        rows.append(row)
        print(row, flush=True)
        write_partial(args, "mjx_env_batch", _result(rows, c, calls, with_brax))
    done = with_brax and not stopped
    return {**_result(rows, c, calls, with_brax), "complete": done}


def _result(rows: list[dict], c: dict, calls: int, with_brax: bool) -> dict:
    out = {"rows": rows, "summary": summarize(rows), "sizes": c, "calls": calls}
    if not with_brax:
        out["note"] = "skipped: no brax (jaxrl only)"
    return out


def plot(js: dict, path) -> None:
    """env steps/s against the number of envs (log2 axis), one line per series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs_ = sorted({r["env"] for r in js["rows"]})
    fig, axes = plt.subplots(1, len(envs_), figsize=(5 * len(envs_), 3.8), squeeze=False)
    for ax, env in zip(axes[0], envs_, strict=True):
        for impl, wrapped, style in (("jaxrl", False, "C0-"), ("jaxrl", True, "C0--"),
                                     ("brax", False, "C1-"), ("brax", True, "C1--")):  # fmt: skip
            rs = sorted((r for r in js["rows"] if (r["env"], r["impl"], r["wrapped"]) ==
                         (env, impl, wrapped) and r.get("env_steps_per_s")),
                        key=lambda r: r["num_envs"])  # fmt: skip
            if rs:
                ax.plot([r["num_envs"] for r in rs], [r["env_steps_per_s"] for r in rs], style,
                        marker="o", label=f"{impl}{' wrapped' if wrapped else ''}")  # fmt: skip
        ax.set(xscale="log", xlabel="envs in the batch", ylabel="env steps / s", title=env)
        ax.legend(fontsize=8)
    fig.suptitle(f"MJX env steps/s against the batch size ({js.get('device', '')})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["BATCHES", "plot", "run", "summarize", "units"]

if __name__ == "__main__":
    section_main("mjx_env_batch", run)
