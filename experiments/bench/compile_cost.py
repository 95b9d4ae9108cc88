"""Where compilation time goes, and what a relaunch costs (issue 25).

    python -m experiments.bench.compile_cost --out benchmarks/<device-slug> [--quick]

Two measurements, each in fresh child processes (nothing cached in memory):

* **Per program.** The programs of ``jaxrl train`` (a :class:`~jaxrl.workflow.sweep.
  SegmentedSweep` of 2 seeds): ``init``, ``segmentK`` (the segment of ``K`` updates, the
  CLI's automatic length; CartPole: 39 updates, ``K = 2``), the remainder segment when ``K``
  does not divide the run, and ``finalize``, each with its tracing + lowering and
  its XLA compilation (no persistent cache); ``evaluation`` is what in-program evaluation
  (``--eval-every``) adds to the segment; ``estimate trace`` is a second trace of ``init`` and
  ``update`` (``jax.eval_shape``), what the CLI's disk estimate costs before compiling.
  CartPole-v1 PPO everywhere; MJX Ant PPO (brax's settings, fewer envs with ``--quick``) on a
  GPU only.
* **Three launches** of ``jaxrl train --algo ppo --env CartPole-v1 --num-seeds 2`` sharing
  one fresh persistent compilation cache: the first, the same command again, and the same
  command with ``--learning-rate 3e-4``. Per launch: wall seconds (process start to exit),
  seconds from process start to the first dispatched update (``summary.json``'s
  ``process_start_to_train_start_s``), the compile seconds the run reports, and the files
  it added to the cache (0: every program was a cache hit).

Targets (issue 25): a relaunch with only a numeric field changed within 1.2x the wall of an
identical relaunch; an identical relaunch reaching its first update at least 5x sooner than
the first launch; MJX Ant PPO's programs compiling cold in at most 20 s on the H100 (GPU
only: pending on a CPU). Writes ``compile_cost.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from experiments.bench.common import SectionArgs, section_main, target

NAME = "compile_cost"
SEEDS = 2


def _config(workload: str, quick: bool):
    """``(env name, PPOConfig)`` of a workload: CartPole-v1 at PPO's defaults, or MJX Ant at
    brax's settings (``--quick``: 32 envs and 4 updates; else 10 updates)."""
    from jaxrl.agents.ppo import PPOConfig

    if workload == "ppo_cartpole":
        return "CartPole-v1", PPOConfig(total_timesteps=_cartpole_steps(quick))
    from experiments.mjx.configs import ppo_settings

    brax = ppo_settings("ant")
    if quick:
        brax = dataclasses.replace(brax, num_envs=32, batch_size=32)
    updates = 4 if quick else 10
    return "ant", dataclasses.replace(
        brax, num_timesteps=updates * brax.steps_per_update
    ).ppo_config()


def _cartpole_steps(quick: bool) -> int:
    return 4096 if quick else 20_000


def _segment_updates(num_updates: int) -> int:
    """``jaxrl train``'s automatic segment length (about 1/20 of the run)."""
    return max(1, -(-num_updates // 20))


def _programs(workload: str, quick: bool) -> list[dict[str, Any]]:
    """Trace/lower and compile seconds of every program of one run (child process)."""
    import jax

    import envs
    from jaxrl.agents import ppo
    from jaxrl.evaluate import with_evaluation
    from jaxrl.workflow.sweep import SegmentedSweep

    env_name, config = _config(workload, quick)
    env, params = envs.make(env_name)

    def plain(cfg):
        return ppo.make_train(cfg, env, params)

    def evaluated(cfg):
        act = ppo.make_policy(cfg, env, params)
        return with_evaluation(plain(cfg), act, env, params, 10, 4, 1000)

    rows = []
    t0 = time.perf_counter()
    trainer = plain(config)
    carry = jax.eval_shape(trainer.init, jax.random.key(0))
    jax.eval_shape(trainer.update, carry)
    estimate_s = time.perf_counter() - t0
    segment = {}
    for label, make in (("train", plain), ("train+evaluation", evaluated)):
        seg = SegmentedSweep(make, config, None, num_seeds=SEEDS, chunk_size=SEEDS)
        u = seg.num_updates
        k = _segment_updates(u)
        inputs = seg.inputs(0)
        state = seg.init(inputs)
        history = []
        for start in range(0, u, k):
            state, m = seg.run(state, inputs, start, min(k, u - start))
            history.append(m)
        metrics = {n: jax.numpy.concatenate([h[n] for h in history], axis=1) for n in history[0]}
        jax.block_until_ready(seg.finalize(state, metrics, inputs))
        segment[label] = seg.compile_seconds[f"segment{k}"] + seg.lower_seconds[f"segment{k}"]
        if label == "train+evaluation":
            continue
        for name in seg.compile_seconds:
            rows.append({
                "workload": workload, "program": name,
                "trace_lower_s": round(seg.lower_seconds[name], 3),
                "compile_s": round(seg.compile_seconds[name], 3),
            })  # fmt: skip
    rows.append({
        "workload": workload, "program": "evaluation (added to the segment)",
        "compile_s": round(segment["train+evaluation"] - segment["train"], 3),
    })  # fmt: skip
    rows.append({
        "workload": workload, "program": "estimate trace (eval_shape of init + update)",
        "trace_lower_s": round(estimate_s, 3),
    })  # fmt: skip
    return rows


def _child(workload: str, quick: bool) -> None:
    print(json.dumps(_programs(workload, quick)), flush=True)


def _run_child(workload: str, quick: bool) -> list[dict[str, Any]]:
    cmd = [sys.executable, "-m", __spec__.name, "--child", workload, "--out", "."]
    cmd += ["--quick"] if quick else []
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false"}
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        error = (out.stderr.strip().splitlines() or ["failed"])[-1][:300]
        return [{"workload": workload, "program": "all", "error": error}]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _launches(quick: bool) -> list[dict[str, Any]]:
    """The three ``jaxrl train`` launches sharing one fresh compilation cache."""
    steps = _cartpole_steps(quick)
    base = ["train", "--algo", "ppo", "--env", "CartPole-v1", "--num-seeds", str(SEEDS),
            "--total-timesteps", str(steps), "--no-progress", "--no-plots"]  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory(prefix="jaxrl-compile-cost-") as tmp:
        cache = Path(tmp) / "cache"
        env = {**os.environ, "JAXRL_CACHE_DIR": str(cache)}
        env.pop("XLA_FLAGS", None)  # what a user gets
        launches = (("first", []), ("identical relaunch", []),
                    ("relaunch --learning-rate 3e-4", ["--learning-rate", "3e-4"]))  # fmt: skip
        for i, (label, extra) in enumerate(launches):
            run_dir = Path(tmp) / f"run{i}"
            before = _files(cache)
            t0 = time.perf_counter()
            cmd = [sys.executable, "-m", "jaxrl", *base, "--run-dir", str(run_dir), *extra]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            row = {"launch": label, "wall_s": round(wall, 2)}
            if out.returncode != 0:
                row["error"] = (out.stderr.strip().splitlines() or ["failed"])[-1][:300]
            else:
                timing = json.loads((run_dir / "summary.json").read_text())["timing"]
                row["first_update_s"] = round(timing["process_start_to_train_start_s"], 2)
                row["compile_s"] = round(timing["compile_total_s"], 2)
                row["train_s"] = round(timing["train_s"], 2)
                row["new_cache_files"] = len(_files(cache) - before)
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()} if folder.is_dir() else set()


def run(args: SectionArgs) -> dict[str, Any]:
    import jax

    gpu = jax.default_backend() == "gpu"
    workloads = ["ppo_cartpole"] + (["ppo_ant"] if gpu else [])
    rows = []
    for workload in workloads:
        rows += _run_child(workload, args.quick)
    launches = _launches(args.quick)
    first, same, changed = launches
    ok = all("error" not in r for r in launches)
    ratio = changed["wall_s"] / same["wall_s"] if ok else None
    speedup = first["first_update_s"] / same["first_update_s"] if ok else None
    ant = [r for r in rows if r.get("workload") == "ppo_ant" and "compile_s" in r]
    ant_s = sum(r["compile_s"] for r in ant if not r["program"].startswith("evaluation")) or None
    targets = {
        "numeric_relaunch": target("numeric relaunch wall / identical relaunch wall", "<= 1.2",
                                   ratio, None if ratio is None else ratio <= 1.2),
        "relaunch_first_update": target(
            "first launch / identical relaunch, time to first update", ">= 5", speedup,
            None if speedup is None else speedup >= 5),
        "ant_cold_compile": target("MJX Ant PPO programs, cold compile s (H100)", "<= 20", ant_s,
                                   None if ant_s is None or not gpu else ant_s <= 20),
    }  # fmt: skip
    return {"rows": rows + launches, "targets": targets, "seeds": SEEDS}


def render(js: dict[str, Any]) -> str:
    """The two tables of the section (per program; the three launches), for
    ``experiments.bench.make_tables``."""

    def cell(x: Any) -> str:
        return "" if x is None else f"{x:.2f}" if isinstance(x, float) else str(x)

    programs = [r for r in js["rows"] if "program" in r]
    launches = [r for r in js["rows"] if "launch" in r]
    lines = ["| workload | program | trace + lower s | XLA compile s |", "|---|---|---|---|"]
    lines += [f"| {r['workload']} | {r['program']} | {cell(r.get('trace_lower_s'))} | "
              f"{cell(r.get('compile_s', r.get('error')))} |" for r in programs]  # fmt: skip
    lines += ["", "| launch | wall s | first update s | compile s | new cache files |",
              "|---|---|---|---|---|"]  # fmt: skip
    lines += [f"| {r['launch']} | {cell(r['wall_s'])} | {cell(r.get('first_update_s'))} | "
              f"{cell(r.get('compile_s', r.get('error')))} | {cell(r.get('new_cache_files'))} |"
              for r in launches]  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict | None:
    argv = sys.argv[1:] if argv is None else argv
    if "--child" in argv:  # a measuring subprocess: ``--child WORKLOAD [--quick]``, internal
        _child(argv[argv.index("--child") + 1], "--quick" in argv)
        return None
    return section_main(NAME, run, argv)


if __name__ == "__main__":
    main()
