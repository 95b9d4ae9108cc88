"""Section ``tabular``: Q-learning steps/s vs parallel seeds and vs a NumPy loop.

Runs :mod:`experiments.bench_tabular` (step mode, 2,000 steps per seed, 10x10 gridworld) at
1, 64, 1,024, 16,384 and 131,072 seeds; targets (issue 3, asked for an H100): >= 2e9 env
steps/s at 2^17 seeds and >= 10,000x the NumPy loop.
"""

from __future__ import annotations

import shutil
import tempfile

from experiments import bench_tabular
from experiments.bench.common import SectionArgs, call_main, read_json, section_main, target

FULL = ["--seeds", "1,64,1024,16384,131072", "--modes", "steps", "--repeats", "3"]
QUICK = ["--seeds", "1,4", "--modes", "steps,episodes", "--steps", "200",
         "--steps-per-update", "100", "--episodes", "2", "--numpy-steps", "2000",
         "--repeats", "1"]  # fmt: skip


def run(args: SectionArgs) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        argv = (QUICK if args.quick else FULL) + ["--out", tmp]
        call_main(bench_tabular.main, "bench_tabular", argv)
        result = read_json(f"{tmp}/{bench_tabular.NAME}.json")
        shutil.copyfile(f"{tmp}/{bench_tabular.NAME}.png", args.out / "tabular.png")
    best = max(result["jax"]["steps"], key=lambda r: r["num_seeds"])
    result["targets"] = {
        "tabular_steps_per_s": target(
            f"tabular Q-learning env steps/s at {best['num_seeds']:,} seeds", ">= 2e9",
            best["steps_per_s"], best["steps_per_s"] >= 2e9),
        "tabular_vs_numpy": target(
            "tabular Q-learning vs the NumPy loop", ">= 10,000x",
            best["speedup_vs_numpy"], best["speedup_vs_numpy"] >= 1e4),
    }  # fmt: skip
    result["command_detail"] = "python -m experiments.bench_tabular " + " ".join(
        QUICK if args.quick else FULL
    )
    return result


if __name__ == "__main__":
    section_main("tabular", run)
