"""Section ``workflow``: cost of the ``jaxrl train`` workflow (segments + progress + checkpoints)
and of a relaunch with the compilation cache.

    python -m experiments.bench.workflow --out DIR [--quick]

Two measurements on one algorithm/env (:class:`Settings`; PPO on CartPole-v1, 16 seeds, 20
segments; ``--quick``: tabular Q-learning on cliff walking, tiny):

1. **Steady-state overhead.** The fully fused ``jit(vmap(trainer))`` program (the ceiling)
   against the ``jaxrl train`` driver on the same batch: ``segments`` jitted calls, the
   in-program progress callback every ``progress_interval`` updates (``lax.cond`` +
   ``jax.debug.callback``, once per update for the whole batch), host work pipelined behind
   the next segment, an orbax checkpoint after every segment, metrics on disk. Compilation is
   excluded from both (median of ``repeats`` runs); target (issue 6): <= 3% slower. A variant
   with progress reported only between segments (``progress_interval=0``) is timed too.
2. **Relaunch with the compilation cache.** ``python -m jaxrl train`` twice, as separate
   processes sharing a fresh ``JAXRL_CACHE_DIR``: time from process start to training start
   (imports, tracing, compilation or cache load) and the compile phase alone, first vs second
   launch; target: >= 5x sooner. (JAX never caches programs that contain host callbacks, so
   these launches use ``--progress-interval 0``: progress between segments.)

Writes ``DIR/workflow.json`` and ``DIR/workflow.png``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiments.bench.common import SectionArgs, section_main, target


@dataclasses.dataclass(frozen=True)
class Settings:
    algo: str = "ppo"  # algorithm (jaxrl list)
    env: str = "CartPole-v1"  # environment
    num_seeds: int = 16  # seeds in the batch
    # more `jaxrl train` flags: 480 updates of 64 x 128 steps = 20 segments of 24, no remainder
    train_args: str = "--num-envs 64 --unroll-length 128 --total-timesteps 3932160"
    segments: int = 20  # segments of the workflow run
    progress_interval: int = 5  # in-program progress every N updates
    repeats: int = 2  # timed runs per mode (median)
    launches: bool = True  # also time first vs second launch with the compilation cache


QUICK = Settings(
    algo="tabular",
    env="cliff_walking",
    num_seeds=4,
    train_args="--num-episodes 200 --max-episode-steps 300",
    segments=10,
    progress_interval=5,
    repeats=2,
)


def train_argv(args: Settings) -> list[str]:
    return ["--algo", args.algo, "--env", args.env, "--num-seeds", str(args.num_seeds),
            *shlex.split(args.train_args)]  # fmt: skip


def steady_state(args: Settings) -> list[dict]:
    from jaxrl.cli.args import parse_train
    from jaxrl.cli.bench import compare
    from jaxrl.cli.train import auto_segment_updates, build_sweep, setup_jax

    req = parse_train([*train_argv(args), "--no-compile-cache"])
    setup_jax(req.options)
    num_updates = build_sweep(req.spec, req.config).num_updates
    k = auto_segment_updates(num_updates, args.segments)
    spec = dataclasses.replace(req.spec, segment_updates=k)
    req = dataclasses.replace(req, spec=spec)
    variants = [{"progress": True, "progress_interval": i} for i in (args.progress_interval, 0)]
    rows = compare(req, args.repeats, variants)
    for r in rows:
        r["num_updates"], r["segment_updates"] = num_updates, k
    return rows


def launch(args: Settings, cache: Path, run_dir: Path) -> dict:
    cmd = [sys.executable, "-m", "jaxrl", "train", *train_argv(args), "--run-dir", str(run_dir),
           "--progress-interval", "0", "--no-plots", "--no-progress"]  # fmt: skip
    env = dict(os.environ, JAXRL_CACHE_DIR=str(cache))
    t = time.time()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.time() - t
    if out.returncode:
        raise RuntimeError(f"launch failed:\n{out.stderr[-3000:]}")
    summary = json.loads((run_dir / "summary.json").read_text())
    timing = summary["timing"]
    return {
        "process_start_to_train_start_s": timing["process_start_to_train_start_s"],
        "lower_s": sum(timing["lower_s"].values()),
        "compile_s": sum(timing["compile_s"].values()),
        "train_s": timing["train_s"],
        "wall_s": wall,
    }


def launches(args: Settings) -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="jaxrl-bench-cache-") as tmp:
        tmp = Path(tmp)
        return [launch(args, tmp / "cache", tmp / f"run{i}") for i in range(2)]


def measure(args: Settings) -> dict:
    """Both measurements; prints their tables and returns the result of the section."""
    import jax

    device = f"{jax.devices()[0].device_kind} x{jax.device_count()}"
    rows = steady_state(args)
    print(f"\nSteady state ({device}; {args.algo} on {args.env}, {args.num_seeds} seeds, "
          f"{rows[0]['num_updates']} updates, segments of {rows[0]['segment_updates']}):")  # fmt: skip
    print("| mode | compile s | run s | env steps/s | overhead |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['mode']} | {r['compile_s']:.2f} | {r['run_s']:.3f} | "
              f"{r['env_steps_per_s']:.4g} | {r['overhead_pct']:+.1f}% |")  # fmt: skip
    result = {"device": device, "args": dataclasses.asdict(args), "steady_state": rows}
    if args.launches:
        first, second = launches(args)
        speedup = first["process_start_to_train_start_s"] / second["process_start_to_train_start_s"]
        compile_speedup = (first["lower_s"] + first["compile_s"]) / (
            second["lower_s"] + second["compile_s"]
        )
        print("\nLaunches (separate processes, shared compilation cache):")
        print("| launch | to training start s | trace+lower s | compile s | total wall s |")
        print("|---|---|---|---|---|")
        for name, r in (("first", first), ("second", second)):
            print(f"| {name} | {r['process_start_to_train_start_s']:.2f} | {r['lower_s']:.2f} | "
                  f"{r['compile_s']:.2f} | {r['wall_s']:.2f} |")  # fmt: skip
        print(f"second launch reaches training {speedup:.1f}x sooner "
              f"(trace+compile phase {compile_speedup:.1f}x)")  # fmt: skip
        result["launches"] = {"first": first, "second": second, "speedup": speedup,
                              "compile_phase_speedup": compile_speedup}  # fmt: skip
    return result


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["steady_state"]
    ncols = 2 if "launches" in result else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6 * ncols, 3.5), squeeze=False)
    ax = axes[0, 0]
    ax.barh([r["mode"] for r in rows], [r["env_steps_per_s"] for r in rows], color="C0")
    ax.set_xlabel("env steps / s (steady state)")
    ax.invert_yaxis()
    ax.set_title(result["device"])
    if "launches" in result:
        ax = axes[0, 1]
        la = result["launches"]
        names = ["first", "second"]
        ax.bar(names, [la[n]["process_start_to_train_start_s"] for n in names], color="C1")
        ax.set_ylabel("process start -> training start (s)")
        ax.set_title(f"compilation cache: {la['speedup']:.1f}x sooner")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args: SectionArgs) -> dict:
    result = measure(QUICK if args.quick else Settings())
    plot(result, args.out / "workflow.png")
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


__all__ = ["QUICK", "Settings", "launches", "measure", "run", "steady_state"]

if __name__ == "__main__":
    section_main("workflow", run)
