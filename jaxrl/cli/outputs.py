"""The outputs of a finished ``jaxrl train`` run: the tidy table, the summary, the plots."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

NONFINITE = "nonfinite"


def block(driver, runs: np.ndarray, history: dict, start: int, stop: int) -> dict[str, np.ndarray]:
    """Tidy rows of updates ``start + 1 .. stop`` of a chunk's runs ``runs`` from its history
    ``{name: [runs, updates]}``: the sweep's per-update ``nonfinite`` flag becomes the
    cumulative ``diverged`` column (all False when the sweep does not report it)."""
    from jaxrl.workflow.summary import cumulative_diverged, tidy_metrics

    plan = driver.seg.plan
    metrics = {k: np.asarray(v)[:, start:stop] for k, v in history.items() if k != NONFINITE}
    if NONFINITE in history:
        metrics["diverged"] = cumulative_diverged(history[NONFINITE])[:, start:stop]
    else:
        metrics["diverged"] = np.zeros((len(runs), stop - start), bool)
    return tidy_metrics(plan.grid, plan.num_seeds, metrics, runs=runs, start=start)


def _timing(driver) -> dict[str, Any]:
    seg, t = driver.seg, driver.timing
    train_s = float(sum(driver.chunk_train_s.values()))
    return {
        "lower_s": dict(seg.lower_seconds),
        "compile_s": dict(seg.compile_seconds),
        "compile_total_s": driver._compile_total(),  # this launch
        "train_s": train_s,  # every launch: the time that produced the kept results
        "train_s_this_launch": t["train_s"],
        "chunk_train_s": [driver.chunk_train_s[c] for c in sorted(driver.chunk_train_s)],
        "checkpoint_s": t["checkpoint_s"],
        "checkpoints_written": driver.checkpoints_written,
        "wall_s": t["wall_s"],
        "process_start_to_train_start_s": (
            driver.train_start - _process_start() if driver.train_start else None
        ),
    }


def _process_start() -> float:
    from jaxrl.cli.train import PROCESS_START

    return PROCESS_START


def finish(driver, results: dict[int, dict[str, np.ndarray]]) -> dict[str, Any]:
    """Write ``metrics.npz``, ``summary.json`` and the plots (process 0); print the table."""
    from jaxrl.workflow.runs import atomic_write, to_csv, write_json
    from jaxrl.workflow.summary import concat_columns, count_diverged, format_summary, summarize

    seg, plan, spec = driver.seg, driver.seg.plan, driver.spec
    columns = concat_columns(
        [
            block(driver, plan.chunk_runs(c), results[c], 0, seg.chunk_num_updates(c))
            for c in sorted(results)
        ]
    )
    grid_names = tuple(plan.grid)
    rows = summarize(columns, grid_names)
    steps = [r["env_steps"][:, -1].sum() for r in results.values() if "env_steps" in r]
    total_steps = float(sum(steps)) if steps else math.nan
    timing = _timing(driver)
    train_s = timing["train_s"]
    summary = {
        "algo": spec.algo,
        "env": spec.env,
        "fingerprint": driver.fingerprint,
        "num_updates": seg.num_updates,
        "group_num_updates": list(getattr(seg, "group_num_updates", [seg.num_updates])),
        "num_runs": plan.total,
        "num_chunks": plan.num_chunks,
        "chunk_size": plan.chunk_size,
        "segment_updates": spec.segment_updates,
        "fused": spec.fused,
        "progress_interval": seg.progress_interval,
        "eval_every": spec.eval_every,
        "eval_episodes": spec.eval_episodes,
        "resumed": driver.req.resume,
        "complete": True,
        "metric": "episode_return",
        "final_fraction": 0.1,
        "diverged_runs": count_diverged(rows),
        "configs": rows,
        "env_steps": total_steps,
        "env_steps_per_s": total_steps / train_s if train_s > 0 else None,
        "timing": timing,
    }
    rd = driver.rd
    if driver.main:
        text = to_csv(columns)
        if driver.log.size() != len(text.encode()):  # (a bug if it ever happens: repair it)
            print(f"jaxrl: warning: rewriting {rd.metrics_csv}", file=driver.stream)
            atomic_write(rd.metrics_csv, text)
        rd.write_metrics(columns)
        write_json(rd.summary, summary)
        if driver.opts.plots and "episode_return" in columns:
            from jaxrl.workflow.plotting import plot_runs

            plot_runs([rd.path])
    if driver.main and driver.verbose:
        print(format_summary(rows, grid_names, "episode_return"))
        sps = summary["env_steps_per_s"]
        print(
            f"compile {timing['compile_total_s']:.2f}s, train {train_s:.2f}s, "
            f"checkpoints {timing['checkpoint_s']:.2f}s"
            + (f", {sps:.4g} env steps/s" if sps else "")
            + f"; run directory {rd.path}"
        )
    return summary


def already_complete(rd, spec) -> dict[str, Any] | None:
    """The run directory's summary when it is complete for ``spec``, else ``None``."""
    import json

    if not rd.summary.is_file():
        return None
    try:
        summary = json.loads(rd.summary.read_text())
    except ValueError:
        return None
    if not summary.get("complete") or summary.get("fingerprint") != spec.fingerprint():
        return None
    return summary


def divergence_warning(summary: dict[str, Any]) -> str | None:
    """The CLI's warning for a complete run with diverged runs (``None``: none diverged)."""
    bad = int(summary.get("diverged_runs") or 0)
    if not summary.get("complete") or not bad:
        return None
    where = "; ".join(
        f"config {r['config']}: seeds {', '.join(map(str, r['diverged_seeds']))}"
        for r in summary["configs"]
        if r.get("diverged")
    )
    return (
        f"{bad} of {summary['num_runs']} runs diverged (a non-finite loss or parameter: {where}); "
        "they are excluded from the summary and the plots"
    )


__all__ = ["already_complete", "block", "divergence_warning", "finish"]
