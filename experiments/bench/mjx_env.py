"""Section ``mjx_env``: raw MJX env steps/s at 4,096 envs, plain and with the training
wrappers, Ant and Humanoid, jaxrl's envs vs brax's (``backend="mjx"``), same device.

Runs :func:`experiments.bench_mjx_env.main` (zero actions, one ``jit(vmap(step))`` call per
env step, median of 5 x 20 calls). ``--quick``: Hopper, 2 envs, raw only. Without brax only jaxrl's
envs are timed (recorded in ``note``).
"""

from __future__ import annotations

import shutil
import tempfile

from experiments import bench_mjx_env
from experiments.bench.common import SectionArgs, have, section_main

FULL = ["--envs", "ant", "humanoid", "--num-envs", "4096", "--calls", "20", "--repeats", "5"]
QUICK = ["--envs", "hopper", "--num-envs", "2", "--calls", "1", "--repeats", "1"]


def run(args: SectionArgs) -> dict:
    # quick: raw only (the wrapped envs are compiled by the mjx_ppo/mjx_sac quick runs)
    argv = list(QUICK) if args.quick else FULL + ["--wrapped"]
    with_brax = have("brax")
    if not with_brax:
        argv.append("--no-brax")
    with tempfile.TemporaryDirectory() as tmp:
        rows = bench_mjx_env.main(argv + ["--out", tmp])
        shutil.copyfile(f"{tmp}/bench_mjx_env.png", args.out / "mjx_env.png")
    result = {"rows": rows, "complete": with_brax,
              "command_detail": "python -m experiments.bench_mjx_env " + " ".join(argv)}  # fmt: skip
    if not with_brax:
        result["note"] = "skipped: no brax (jaxrl only)"
    return result


if __name__ == "__main__":
    section_main("mjx_env", run)
