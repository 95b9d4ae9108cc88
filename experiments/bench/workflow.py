"""Section ``workflow``: cost of segments + progress + checkpoints, and the compile cache.

Runs :mod:`experiments.bench_workflow` (PPO on CartPole-v1, 16 seeds, 20 segments; tabular
and tiny with ``--quick``). Targets (issue 6): the workflow <= 3% slower than the fused
program in steady state; a relaunch reaches training >= 5x sooner with the compilation cache.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
from pathlib import Path

from experiments import bench_workflow
from experiments.bench.common import SectionArgs, read_json, section_main, target


def run(args: SectionArgs) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        wargs = bench_workflow.Args(small=args.quick, out=Path(tmp))
        if not args.quick:
            wargs = dataclasses.replace(wargs, repeats=2)
        bench_workflow.main(wargs)
        result = read_json(Path(tmp) / "bench_workflow.json")
        shutil.copyfile(Path(tmp) / "bench_workflow.png", args.out / "workflow.png")
    rows = result["steady_state"]
    workflow = rows[1:]  # rows[0] is the fused program
    worst = max(r["overhead_pct"] for r in workflow) if workflow else None
    best = min(r["overhead_pct"] for r in workflow) if workflow else None
    launches = result.get("launches", {})
    speedup = launches.get("speedup")
    result["targets"] = {
        "workflow_overhead": target(
            "workflow (segments + progress + checkpoints) vs the fused program, best mode",
            "<= 3%", best, None if best is None else best <= 3.0, worst_mode_pct=worst),
        "workflow_relaunch": target(
            "second launch reaches training sooner (compilation cache)", ">= 5x",
            speedup, None if speedup is None else speedup >= 5.0,
            compile_phase_speedup=launches.get("compile_phase_speedup")),
    }  # fmt: skip
    return result


if __name__ == "__main__":
    section_main("workflow", run)
