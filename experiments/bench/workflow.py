"""Section ``workflow``: cost of the ``jaxrl train`` workflow (segments + progress; checkpoints
apart) and of a relaunch with the compilation cache.

    python -m experiments.bench.workflow --out DIR [--quick]

Two measurements on one algorithm/env (:class:`Settings`; PPO on CartPole-v1, 16 seeds, 240
updates in 10 segments of 24; ``--quick``: tabular Q-learning on cliff walking, tiny):

1. **Relaunch with the compilation cache** (first, so that it is recorded even when the rest
   runs out of time). ``python -m jaxrl train`` twice, as separate processes sharing a fresh
   ``JAXRL_CACHE_DIR``, on a short run (``launch_args``: 2 segments of the same length):
   time from process start to training start (imports, tracing, compilation or cache load)
   and the trace + compile phase alone, first vs second launch; target: >= 5x sooner. (JAX
   never caches programs that contain host callbacks: these launches report progress between
   segments, ``--progress-interval 0``.)
2. **Steady state** (compilation excluded, median of ``repeats`` runs, env steps of the same
   batch in every mode). The ceiling is the fully fused ``jit(vmap(trainer))`` program. The
   ``jaxrl train`` driver runs on the same batch in three modes:

   * ``segments + progress``: ``segments`` jitted calls with host work (metrics fetched once
     per segment and appended to ``metrics.csv`` with fsync, progress reported) pipelined
     behind the next segment; checkpoints only at the chunk's end, and the time spent in that
     one checkpoint (``checkpoint_s``) is subtracted (``run_s_no_ckpt_s``). This is what the
     target measures: <= 3% slower than the fused program.
   * the same with an orbax checkpoint after every segment (``--checkpoint-every 1``, the CLI
     default; a save is skipped while the previous one is still being written): the cost per
     checkpoint written and as % of the fused run are reported apart (``checkpoints``).
   * the same with the in-program progress callback every ``progress_interval`` updates
     (``lax.cond`` + ``jax.debug.callback``, once per update for the whole batch).
   * the driver with one call per chunk (``--fused``: the segment program's shape, metrics
     fetched and written at the end, no checkpoints): against it, the cost of segmenting
     alone; against the fused ceiling, the cost of the driver's program and its outputs.

On an H100 the section takes about 90 s: the modes run in this order, the launches first.

``DIR/workflow.json`` is rewritten after every measurement (``"partial": true, "complete":
false`` until the end), so a run cut short keeps what it measured. Also writes
``DIR/workflow.png``.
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

from experiments.bench.common import SectionArgs, section_main, target, write_partial

NEVER = 1 << 30  # --checkpoint-every: only the chunk's final checkpoint


@dataclasses.dataclass(frozen=True)
class Settings:
    algo: str = "ppo"  # algorithm (jaxrl list)
    env: str = "CartPole-v1"  # environment
    num_seeds: int = 16  # seeds in the batch
    # more `jaxrl train` flags: 240 updates of 64 x 128 steps = 10 segments of 24, no remainder
    train_args: str = "--num-envs 64 --unroll-length 128 --total-timesteps 1966080"
    segments: int = 10  # segments of the workflow run
    progress_interval: int = 5  # in-program progress every N updates
    repeats: int = 2  # timed runs per mode (median)
    launches: bool = True  # also time first vs second launch with the compilation cache
    # flags added to train_args for the two launches: a short run, same segment length
    launch_args: str = "--total-timesteps 393216 --segment-updates 24"


QUICK = Settings(
    algo="tabular",
    env="cliff_walking",
    num_seeds=4,
    train_args="--num-episodes 40 --max-episode-steps 300",
    segments=2,
    progress_interval=5,
    repeats=1,  # a quick timing needs one run per mode
    launch_args="",
)


def train_argv(args: Settings) -> list[str]:
    return [
        "--algo",
        args.algo,
        "--env",
        args.env,
        "--num-seeds",
        str(args.num_seeds),
        *shlex.split(args.train_args),
    ]


def workflow_modes(args: Settings) -> list[tuple[str, dict]]:
    """``(key, label, RunOptions overrides)`` of the driver modes, the target's first."""
    base = {"progress": True, "progress_interval": 0, "checkpoint_every": NEVER}
    n = args.progress_interval
    return [
        ("segments_progress", "segments + progress", base),
        (
            "segments_progress_checkpoints",
            "segments + progress + checkpoint/segment",
            {**base, "checkpoint_every": 1},
        ),
        (
            "segments_progress_in_program",
            f"segments + in-program progress/{n}",
            {**base, "progress_interval": n},
        ),
        (
            "driver_fused",
            "driver, one call per chunk (--fused)",
            {"progress": True, "progress_interval": 0, "fused": True},
        ),
    ]


def _request(args: Settings):
    from jaxrl.cli.args import parse_train
    from jaxrl.cli.build import setup_jax
    from jaxrl.workflow.build import auto_segment_updates, build_sweep

    req = parse_train([*train_argv(args), "--no-compile-cache"])
    setup_jax(req.options)
    num_updates = build_sweep(req.spec, req.config).num_updates
    k = auto_segment_updates(num_updates, args.segments)
    spec = dataclasses.replace(req.spec, segment_updates=k)
    return dataclasses.replace(req, spec=spec), num_updates, k


def steady_state(args: Settings, on_row=None) -> list[dict]:
    """The fused row, then one row per :func:`workflow_modes` (``on_row(rows)`` after each)."""
    from jaxrl.cli.bench import time_fused, time_workflow

    req, num_updates, k = _request(args)
    rows = []
    for key, label, overrides in [("fused", None, None), *workflow_modes(args)]:
        if overrides is None:
            row = time_fused(req, args.repeats)
        else:
            fused = overrides.get("fused", False)
            spec = dataclasses.replace(req.spec, fused=True, segment_updates=None)
            run_req = dataclasses.replace(req, spec=spec) if fused else req
            row = time_workflow(run_req, args.repeats, **overrides)
            row["mode"] = label if fused else f"{label} (K={k})"
            if key != "segments_progress_checkpoints":  # the final checkpoint's time apart
                row["run_s_no_ckpt_s"] = row["run_s"] - row["checkpoint_s"]
        row["key"], row["num_updates"] = key, num_updates
        row["segment_updates"] = None if key == "driver_fused" else k
        rows.append(row)
        _overheads(rows)
        if on_row is not None:
            on_row(rows)
    return rows


def _overheads(rows: list[dict]) -> None:
    """Fill env steps of the fused row and every row's overhead vs the fused run."""
    fused = rows[0]
    if len(rows) > 1:
        fused["env_steps"] = rows[1]["env_steps"]
        fused["env_steps_per_s"] = fused["env_steps"] / fused["run_s"]
    for r in rows:
        r["overhead_pct"] = 100.0 * (r["run_s"] / fused["run_s"] - 1.0)
        if "run_s_no_ckpt_s" in r:
            r["overhead_no_ckpt_pct"] = 100.0 * (r["run_s_no_ckpt_s"] / fused["run_s"] - 1.0)


def checkpoint_cost(rows: list[dict]) -> dict | None:
    """Cost of a checkpoint after every segment: the run's extra seconds over the same mode
    with only the final checkpoint, per checkpoint written and as % of the fused run."""
    by = {r["key"]: r for r in rows}
    if "segments_progress_checkpoints" not in by or "segments_progress" not in by:
        return None
    with_ckpt, without = by["segments_progress_checkpoints"], by["segments_progress"]
    extra = with_ckpt["run_s"] - without["run_s_no_ckpt_s"]
    n = with_ckpt["checkpoints_written"]
    return {
        "checkpoints_written": n,
        "segments": with_ckpt["num_updates"] // with_ckpt["segment_updates"],
        "extra_run_s": extra,
        "per_checkpoint_s": extra / n if n else None,
        "blocking_s_per_checkpoint": with_ckpt["checkpoint_s"] / n if n else None,
        "pct_of_fused": 100.0 * extra / by["fused"]["run_s"],
    }


def launch(args: Settings, cache: Path, run_dir: Path) -> dict:
    cmd = [
        sys.executable,
        "-m",
        "jaxrl",
        "train",
        *train_argv(args),
        *shlex.split(args.launch_args),
        "--run-dir",
        str(run_dir),
        "--progress-interval",
        "0",
        "--no-plots",
        "--no-progress",
    ]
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


def launches(args: Settings) -> dict:
    with tempfile.TemporaryDirectory(prefix="jaxrl-bench-cache-") as tmp:
        tmp = Path(tmp)
        first, second = (launch(args, tmp / "cache", tmp / f"run{i}") for i in range(2))

    def phase(r):
        return r["lower_s"] + r["compile_s"]

    return {
        "first": first,
        "second": second,
        "args": args.launch_args,
        "speedup": first["process_start_to_train_start_s"]
        / second["process_start_to_train_start_s"],
        "compile_phase_speedup": phase(first) / phase(second),
    }


def print_launches(la: dict) -> None:
    print("\nLaunches (separate processes, shared compilation cache):")
    print("| launch | to training start s | trace+lower s | compile s | total wall s |")
    print("|---|---|---|---|---|")
    for name in ("first", "second"):
        r = la[name]
        print(
            f"| {name} | {r['process_start_to_train_start_s']:.2f} | {r['lower_s']:.2f} | "
            f"{r['compile_s']:.2f} | {r['wall_s']:.2f} |"
        )
    print(
        f"second launch reaches training {la['speedup']:.1f}x sooner "
        f"(trace+compile phase {la['compile_phase_speedup']:.1f}x)"
    )


def device_name() -> str:
    import jax

    return f"{jax.devices()[0].device_kind} x{jax.device_count()}"


def print_steady(result: dict) -> None:
    rows, args = result["steady_state"], result["args"]
    print(
        f"\nSteady state ({device_name()}; {args['algo']} on {args['env']}, "
        f"{args['num_seeds']} seeds, {rows[0]['num_updates']} updates, segments of "
        f"{rows[0]['segment_updates']}):"
    )
    print("| mode | compile s | run s | env steps/s | overhead | w/o the final checkpoint |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        alone = r.get("overhead_no_ckpt_pct")
        print(
            f"| {r['mode']} | {r['compile_s']:.2f} | {r['run_s']:.3f} | "
            f"{r['env_steps_per_s']:.4g} | {r['overhead_pct']:+.1f}% | "
            f"{'-' if alone is None else f'{alone:+.1f}%'} |"
        )
    ck = result.get("checkpoints")
    if ck:
        print(
            f"checkpoint every segment: {ck['checkpoints_written']} written of "
            f"{ck['segments']} segments, {ck['per_checkpoint_s'] * 1e3:.1f} ms each, "
            f"{ck['pct_of_fused']:+.1f}% of the fused run"
        )


def targets(result: dict) -> dict:
    rows = {r["key"]: r for r in result.get("steady_state", [])}
    main = rows.get("segments_progress")
    value = main["overhead_no_ckpt_pct"] if main else None
    inprog = rows.get("segments_progress_in_program")
    la = result.get("launches", {})
    speedup = la.get("speedup")
    ck = result.get("checkpoints") or {}
    cost = ck.get("pct_of_fused")
    return {
        "workflow_overhead": target(
            "workflow (segments + progress between segments, no checkpoints) vs the fused "
            "program, steady state",
            "<= 3%",
            value,
            None if value is None else value <= 3.0,
            in_program_progress_pct=inprog["overhead_no_ckpt_pct"] if inprog else None,
        ),
        "workflow_checkpoints": {
            **target(
                "extra time of a checkpoint after every segment, % of the fused run (no target)",
                "reported",
                cost,
                None,
                per_checkpoint_s=ck.get("per_checkpoint_s"),
            ),
            **({} if cost is None else {"status": "reported"}),
        },
        "workflow_relaunch": target(
            "second launch reaches training sooner (compilation cache)",
            ">= 5x",
            speedup,
            None if speedup is None else speedup >= 5.0,
            compile_phase_speedup=la.get("compile_phase_speedup"),
        ),
    }


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result.get("steady_state", [])
    ncols = 2 if "launches" in result else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6 * ncols, 3.5), squeeze=False)
    ax = axes[0, 0]
    ax.barh([r["mode"] for r in rows], [r["env_steps_per_s"] for r in rows], color="C0")
    ax.set_xlabel("env steps / s (steady state)")
    ax.invert_yaxis()
    ax.set_title(device_name())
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


def measure(args: Settings, save=None) -> dict:
    """Both measurements (launches first); prints their tables, calls ``save(result)`` after
    each step, returns the result of the section (``targets`` included)."""
    # ("complete": False makes gpu_report run the section again on its next run; the device
    # and its count are the section's provenance, common.meta)
    result = {"args": dataclasses.asdict(args), "partial": True, "complete": False}

    def step():
        result["targets"] = targets(result)
        if save is not None:
            save(result)

    if args.launches:
        try:
            result["launches"] = launches(args)
            print_launches(result["launches"])
        except RuntimeError as exc:  # a failed launch: recorded, the steady state still runs
            result["launches_error"] = str(exc)[-3000:]
            print(f"launches failed: {exc}", file=sys.stderr)
        step()

    def on_row(rows):
        result["steady_state"] = rows
        result["checkpoints"] = checkpoint_cost(rows)
        step()

    steady_state(args, on_row)
    print_steady(result)
    result["partial"], result["complete"] = False, True
    step()
    return result


def run(args: SectionArgs) -> dict:
    def save(result: dict) -> None:  # section_main writes the finished result
        write_partial(args, "workflow", result)

    result = measure(QUICK if args.quick else Settings(), save)
    plot(result, args.out / "workflow.png")
    return result


__all__ = [
    "NEVER",
    "QUICK",
    "Settings",
    "checkpoint_cost",
    "launches",
    "measure",
    "run",
    "steady_state",
    "targets",
    "workflow_modes",
]

if __name__ == "__main__":
    section_main("workflow", run)
