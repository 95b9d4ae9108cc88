"""The outputs of a finished ``jaxrl train`` run: the tidy table, the summary, the plots."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from jaxrl.cli.run_state import PROCESS_START, RunState
from jaxrl.cli.segments import SegmentLoop, tidy_block
from jaxrl.workflow.atomic_io import atomic_write, write_json
from jaxrl.workflow.metrics_csv import to_csv
from jaxrl.workflow.plotting import plot_runs
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.spec import RunSpec
from jaxrl.workflow.summary import (
    concat_columns,
    count_diverged,
    format_summary,
    summarize,
)


def _timing(state: RunState, loop: SegmentLoop, wall_s: float) -> dict[str, Any]:
    seg = state.seg
    return {
        "lower_s": dict(seg.lower_seconds),
        "compile_s": dict(seg.compile_seconds),
        "compile_total_s": state.compile_seconds(),  # this launch
        # every launch: the time that produced the kept results
        "train_s": float(sum(loop.chunk_train_s.values())),
        "train_s_this_launch": loop.train_s,
        "chunk_train_s": [loop.chunk_train_s[c] for c in sorted(loop.chunk_train_s)],
        "checkpoint_s": loop.checkpoint_s,
        "checkpoints_written": loop.checkpoints_written,
        "wall_s": wall_s,
        "process_start_to_train_start_s": (
            loop.train_start - PROCESS_START if loop.train_start else None
        ),
    }


def finish(
    state: RunState, loop: SegmentLoop, results: dict[int, dict[str, np.ndarray]], wall_s: float
) -> dict[str, Any]:
    """Write ``metrics.npz``, ``summary.json`` and the plots (process 0); print the table."""
    seg, plan, spec = state.seg, state.seg.plan, state.spec
    columns = concat_columns(
        [
            tidy_block(plan, plan.chunk_runs(c), results[c], 0, seg.chunk_num_updates(c))
            for c in sorted(results)
        ]
    )
    grid_names = tuple(plan.grid)
    rows = summarize(columns, grid_names)
    steps = [r["env_steps"][:, -1].sum() for r in results.values() if "env_steps" in r]
    total_steps = float(sum(steps)) if steps else math.nan
    timing = _timing(state, loop, wall_s)
    train_s = timing["train_s"]
    summary = {
        "algo": spec.algo,
        "env": spec.env,
        "fingerprint": state.fingerprint,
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
        "resumed": state.req.resume,
        "complete": True,
        "metric": "episode_return",
        "final_fraction": 0.1,
        "diverged_runs": count_diverged(rows),
        "configs": rows,
        "env_steps": total_steps,
        "env_steps_per_s": total_steps / train_s if train_s > 0 else None,
        "timing": timing,
    }
    rd = state.rd
    if state.main:
        text = to_csv(columns)
        if loop.log.size() != len(text.encode()):  # (a bug if it ever happens: repair it)
            print(f"jaxrl: warning: rewriting {rd.metrics_csv}", file=state.stream)
            atomic_write(rd.metrics_csv, text)
        rd.write_metrics(columns)
        write_json(rd.summary, summary)
        if state.opts.plots and "episode_return" in columns:
            plot_runs([rd.path])
    if state.main and state.verbose:
        print(format_summary(rows, grid_names, "episode_return"))
        sps = summary["env_steps_per_s"]
        print(
            f"compile {timing['compile_total_s']:.2f}s, train {train_s:.2f}s, "
            f"checkpoints {timing['checkpoint_s']:.2f}s"
            + (f", {sps:.4g} env steps/s" if sps else "")
            + f"; run directory {rd.path}"
        )
    return summary


def already_complete(rd: RunDir, spec: RunSpec) -> dict[str, Any] | None:
    """The run directory's summary when it is complete for ``spec``, else ``None``."""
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


__all__ = ["already_complete", "divergence_warning", "finish"]
