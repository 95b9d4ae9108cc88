"""Timing of the run workflow against the fully fused program (``jaxrl bench``).

* ``fused``: ``jit(vmap(trainer))`` over the batch, nothing else (the speed ceiling).
* ``workflow``: the ``jaxrl train`` driver (segments, pipelined host work, progress,
  checkpoints, metrics) in a scratch run directory; its ``train_s`` excludes compilation.

Both report steady-state seconds (median of ``repeats`` runs, compilation excluded) and env
steps per second over all runs.
"""

from __future__ import annotations

import dataclasses
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from jaxrl.cli.options import TrainRequest


def time_fused(req: TrainRequest, repeats: int = 3) -> dict[str, Any]:
    """Compile once, then time ``repeats`` calls of ``jit(vmap(trainer))`` per chunk."""
    import jax

    from jaxrl.workflow.build import build_sweep
    from jaxrl.workflow.sweep import config_fn, make_batched

    seg = build_sweep(req.spec, req.config)
    fn = config_fn(seg.make_trainer, seg.base_config)
    inputs = [seg.inputs(c) for c in range(seg.plan.num_chunks)]
    t0 = time.perf_counter()
    compiled = {}  # one program per structural group
    for x in inputs:
        if x.group not in compiled:
            point = seg.plan.group_point(x.group)
            batched = make_batched(fn, req.spec.seed, seg.plan.groups[x.group], point)
            compiled[x.group] = batched.lower(x.seeds, x.hparams).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready([compiled[x.group](x.seeds, x.hparams) for x in inputs])
        times.append(time.perf_counter() - t)
    return _row("fused jit(vmap(trainer))", compile_s, times, float("nan"))


def time_workflow(req: TrainRequest, repeats: int = 3, **overrides: Any) -> dict[str, Any]:
    """Run the ``jaxrl train`` driver ``repeats`` times in scratch run directories (with
    ``overrides`` of its RunOptions); later repeats reuse the first one's programs."""
    from jaxrl.cli.train import Driver

    opts = dataclasses.replace(req.options, plots=False, overwrite=True, **overrides)
    times, ckpt, written, compile_s, steps, summary, sweep = [], [], [], [], 0.0, {}, None
    with tempfile.TemporaryDirectory(prefix="jaxrl-bench-") as tmp:
        for i in range(repeats):
            run = dataclasses.replace(req, options=opts, run_dir=Path(tmp) / f"r{i}", resume=False)
            driver = Driver(run, verbose=False, sweep=sweep)
            summary, sweep = driver.run(), driver.seg
            times.append(summary["timing"]["train_s"])
            ckpt.append(summary["timing"]["checkpoint_s"])
            written.append(summary["timing"]["checkpoints_written"])
            compile_s.append(summary["timing"]["compile_total_s"])
            steps = summary["env_steps"]
    k = summary.get("segment_updates")
    name = "workflow fused" if k is None else f"workflow K={k}"
    if opts.progress:
        name += f" progress/{summary.get('progress_interval') or 'segment'}"
    row = _row(name, compile_s[0], times, steps)
    row["checkpoint_s"] = statistics.median(ckpt)
    row["checkpoint_s_all"], row["checkpoints_written"] = ckpt, statistics.median(written)
    return row


def compare(req: TrainRequest, repeats: int = 3, variants: Any = ({},)) -> list[dict[str, Any]]:
    """The fused program, then the workflow with each dict of RunOptions overrides in
    ``variants``; env steps (the same batch in every mode) come from the workflow runs."""
    rows = [time_fused(req, repeats)]
    rows += [time_workflow(req, repeats, **v) for v in variants]
    steps = rows[1]["env_steps"]
    rows[0]["env_steps"] = steps
    rows[0]["env_steps_per_s"] = steps / rows[0]["run_s"]
    for r in rows:
        r["overhead_pct"] = 100.0 * (r["run_s"] / rows[0]["run_s"] - 1.0)
    return rows


def _row(name: str, compile_s: float, times: list[float], steps: float) -> dict[str, Any]:
    t = statistics.median(times)
    return {
        "mode": name,
        "compile_s": compile_s,
        "run_s": t,
        "run_s_all": times,
        "env_steps": steps,
        "env_steps_per_s": steps / t if t > 0 and steps == steps else float("nan"),
    }


def format_rows(rows: list[dict[str, Any]]) -> str:
    lines = ["| mode | compile s | run s | env steps/s | overhead |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['mode']} | {r['compile_s']:.2f} | {r['run_s']:.3f} | "
            f"{r['env_steps_per_s']:.4g} | {r['overhead_pct']:+.1f}% |"
        )
    return "\n".join(lines)


__all__ = ["compare", "format_rows", "time_fused", "time_workflow"]
