"""The GPU report: every benchmark section in one command, resumable across device calls.

    python -m experiments.bench.gpu_report [--quick] [--out benchmarks] [--only A,B]
        [--time-budget SECONDS] [--archive PATH.tar.gz]

Sections (:data:`SECTIONS`, in this order) run one at a time, each in its own Python process
(``python -m <module> --out benchmarks/<device-slug> [--quick]``), so that a crash, an
out-of-memory error or a time-out in one leaves the others running and every section starts
with the whole accelerator. Each writes ``<section>.json`` (and a PNG where cheap) as soon as
it finishes. A section whose ``<section>.json`` is already there (and complete: not run
without its peer library) is skipped, so a second call over the same folder finishes what
the first could not. A failed section leaves
``<section>.error.json`` (exit status, time-out, the last lines of its output); a section
that cannot run here (a peer library or a learner is missing) leaves
``<section>.skipped.json``. Neither blocks a later retry.

``--time-budget`` bounds the whole call: a section gets ``min(its cap, time left)`` and is
not started when less than half its cap is left (recorded as skipped for time); smaller
sections after it still run. ``report.json`` in the device folder lists what each call did.
``--archive`` rewrites one ``.tar.gz`` of the device folder after every section (a device
whose output folder returns few files gets everything in one file, even when the call is
cut short). At the end the Markdown tables in ``docs/*.md`` are regenerated from the JSON
(:mod:`benchmarks.make_tables`).

``--quick`` runs every section on the CPU with tiny sizes (the test suite does this), so a
GPU call never fails on a typo.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import datetime
import json
import os
import signal
import subprocess
import sys
import tarfile
import threading
import time
from pathlib import Path

from experiments.bench.common import QUICK_XLA_FLAGS, have, slugify, write_json


@dataclasses.dataclass(frozen=True)
class Section:
    name: str
    module: str  # run as ``python -m module --out DIR [--quick]``
    cap_s: int  # time cap on a GPU (seconds; the subprocess is killed after it)
    call: int  # which GPU call it is planned for (docs/benchmarks.md): caps sum <= 480 s
    about: str
    env: tuple[tuple[str, str], ...] = ()  # extra environment variables of its process


SECTIONS: tuple[Section, ...] = (
    Section("rejax_ppo", "experiments.bench.vs_rejax_ppo", 235, 1,
            "PPO 500k steps on CartPole-v1 vs rejax at 1/16/256/1024 seeds; kernel counts"),
    Section("rejax_dqn", "experiments.bench.vs_rejax_dqn", 420, 2,
            "DQN 100k steps on CartPole-v1 vs rejax at 1/16/256/1024 seeds; kernel counts"),
    Section("pqn", "experiments.bench.pqn", 60, 1,
            "PQN vs DQN vs PPO: wall-clock to a greedy 475 on CartPole-v1, 16 seeds"),
    Section("tabular", "experiments.bench.tabular", 40, 1,
            "tabular Q-learning steps/s at 1..131072 seeds vs a NumPy loop"),
    Section("workflow", "experiments.bench.workflow", 100, 1,
            "segments + progress overhead vs the fused program; compile-cache relaunch",
            # it launches `jaxrl train` processes while holding the device itself
            env=(("XLA_PYTHON_CLIENT_PREALLOCATE", "false"),)),
    Section("mjx_ppo_ant", "experiments.bench.mjx_ppo_ant", 380, 3,
            "PPO Ant vs brax's trainer, 3 seeds: speed, compile, first epoch, return"),
    Section("mjx_seeds", "experiments.bench.mjx_seeds", 100, 3,
            "8 seeds of Ant PPO in one program vs 1 seed (wall-clock)"),
    Section("vi_unroll", "experiments.bench.vi_unroll", 30, 1,
            "value iteration with unroll: one large dense MDP vs NumPy"),
    Section("mjx_ppo_humanoid", "experiments.bench.mjx_ppo_humanoid", 420, 4,
            "PPO Humanoid vs brax's trainer, 3 seeds: speed, compile, first epoch, return"),
    Section("mjx_sac", "experiments.bench.mjx_sac", 300, 6,
            "SAC Hopper vs brax's trainer, 2 seeds"),
    Section("dp_solvers", "experiments.bench.dp_solvers", 180, 5,
            "DP solvers to an eps-optimal policy; S = 2^24; sparse vs dense with unroll"),
    Section("suite", "experiments.bench.suite", 300, 5,
            "classic-control suite, every agent, 16 seeds"),
    Section("mjx_env", "experiments.bench.mjx_env", 180, 6,
            "raw and wrapped MJX env steps/s at 4096 envs, Ant and Humanoid, vs brax"),
)  # fmt: skip
BY_NAME = {s.name: s for s in SECTIONS}
QUICK_CAP_S = 1200  # per section in --quick mode (CPU compile times dominate)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="CPU, tiny sizes (smoke run)")
    p.add_argument("--out", type=Path, default=Path("benchmarks"), help="root of device folders")
    p.add_argument("--only", default=None, help="comma-separated sections (default: all)")
    p.add_argument("--time-budget", type=float, default=float("inf"), help="seconds, whole call")
    p.add_argument("--archive", type=Path, default=None, help="tar.gz of the device folder")
    p.add_argument("--force", action="store_true", help="rerun sections whose JSON exists")
    p.add_argument("--docs", type=Path, default=Path("docs"), help="docs to regenerate tables in")
    p.add_argument("--no-tables", action="store_true", help="do not regenerate the docs tables")
    args = p.parse_args(argv)
    names = [s.name for s in SECTIONS]
    if args.only:
        chosen = [x.strip() for x in args.only.split(",") if x.strip()]
        unknown = [x for x in chosen if x not in BY_NAME]
        if unknown:
            raise SystemExit(f"--only: unknown section(s) {unknown}; known: {', '.join(names)}")
        args.sections = [BY_NAME[x] for x in names if x in chosen]
    else:
        args.sections = list(SECTIONS)
    if args.time_budget <= 0:
        raise SystemExit("--time-budget must be > 0 seconds")
    return args


def child_env(quick: bool) -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(x for x in (root, env.get("PYTHONPATH", "")) if x)
    if quick:
        env["JAX_PLATFORMS"] = "cpu"
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {QUICK_XLA_FLAGS}".strip()
    return env


def detect_slug(env: dict[str, str]) -> str:
    """Device slug, asked of a child process (the parent never holds the accelerator)."""
    code = "import jax; print(jax.devices()[0].device_kind)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"cannot initialise JAX:\n{out.stderr[-2000:]}")
    return slugify(out.stdout.strip().splitlines()[-1])


def run_section(section: Section, folder: Path, quick: bool, timeout: float, env) -> dict:
    """Run one section in a subprocess; stream its output; record errors."""
    cmd = [sys.executable, "-m", section.module, "--out", str(folder)] + (["--quick"] * quick)
    tail: collections.deque[str] = collections.deque(maxlen=80)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, env={**env, **dict(section.env)}, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True,
    )  # fmt: skip

    def pump():
        for line in proc.stdout:
            tail.append(line.rstrip("\n"))
            print(f"  [{section.name}] {line}", end="", flush=True)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    timed_out = False
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    reader.join(timeout=10)
    elapsed = time.perf_counter() - t0
    status = outcome(folder, section.name, proc.returncode)
    error_path = folder / f"{section.name}.error.json"
    if status == "error":
        write_json(error_path, {
            "section": section.name, "command": " ".join(cmd), "returncode": proc.returncode,
            "timed_out": timed_out, "timeout_s": timeout, "elapsed_s": elapsed,
            "output_tail": list(tail),
        })  # fmt: skip
    elif error_path.exists():
        error_path.unlink()
    return {"section": section.name, "status": status, "elapsed_s": round(elapsed, 1),
            "timed_out": timed_out}  # fmt: skip


def outcome(folder: Path, name: str, returncode: int) -> str:
    """``ok`` (exit 0 and ``<name>.json`` written), ``skipped`` (exit 0 and only
    ``<name>.skipped.json``) or ``error``: a section's status from its exit and its files."""
    if returncode != 0:
        return "error"
    if (folder / f"{name}.json").exists():
        return "ok"
    return "skipped" if (folder / f"{name}.skipped.json").exists() else "error"


def finished(path: Path) -> bool:
    """A section's JSON is there and complete (a run without its peer library is not)."""
    try:
        return json.loads(path.read_text()).get("complete", True) is not False
    except (OSError, ValueError):
        return False


def archive(folder: Path, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tarfile.open(tmp, "w:gz") as tar:
        tar.add(folder, arcname=folder.name)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    args.started = datetime.datetime.now(datetime.UTC).isoformat()
    start = time.perf_counter()
    env = child_env(args.quick)
    slug = "cpu" if args.quick else detect_slug(env)  # --quick: JAX_PLATFORMS=cpu (child_env)
    folder = args.out / slug
    folder.mkdir(parents=True, exist_ok=True)
    print(f"device folder {folder}; sections: {', '.join(s.name for s in args.sections)}")
    log: list[dict] = []
    for section in args.sections:
        done = folder / f"{section.name}.json"
        left = args.time_budget - (time.perf_counter() - start)
        cap = QUICK_CAP_S if args.quick else section.cap_s
        if finished(done) and not args.force:
            entry = {"section": section.name, "status": "present"}
        elif not have(section.module):
            write_json(folder / f"{section.name}.skipped.json",
                       {"section": section.name, "skipped": f"no module {section.module}"})  # fmt: skip
            entry = {"section": section.name, "status": "skipped", "why": "module missing"}
        elif left < 0.5 * cap:
            entry = {"section": section.name, "status": "skipped_for_time", "left_s": left}
        else:
            print(f"== {section.name} (cap {min(cap, left):.0f} s): {section.about}", flush=True)
            entry = run_section(section, folder, args.quick, min(cap, left), env)
        log.append(entry)
        print(f"== {section.name}: {entry['status']}"
              + (f" in {entry['elapsed_s']:.1f} s" if "elapsed_s" in entry else ""), flush=True)  # fmt: skip
        _write_log(folder, log, args)
        if args.archive:
            archive(folder, args.archive)
    if not args.no_tables:
        _tables(args)
    print(f"report done in {time.perf_counter() - start:.0f} s:")
    for e in log:
        print(f"  {e['section']:12s} {e['status']:16s} {e.get('elapsed_s', '')}")
    if args.archive:
        archive(folder, args.archive)
    return log


def _write_log(folder: Path, log: list[dict], args: argparse.Namespace) -> None:
    path = folder / "report.json"
    history = json.loads(path.read_text()).get("calls", []) if path.exists() else []
    if history and history[-1].get("started") == args.started:
        history = history[:-1]  # this call's own earlier entry
    call = {"started": args.started, "quick": args.quick, "time_budget_s": args.time_budget,
            "sections": log}  # fmt: skip
    write_json(path, {"calls": history + [call]})


def _tables(args: argparse.Namespace) -> None:
    try:
        from benchmarks import make_tables

        changed = make_tables.regenerate(args.out, args.docs)
        print(f"docs tables regenerated: {', '.join(map(str, changed)) or 'no change'}")
    except Exception as e:  # the JSON is what matters; tables can be redone locally
        print(f"docs tables not regenerated: {type(e).__name__}: {e}")


if __name__ == "__main__":
    main()
