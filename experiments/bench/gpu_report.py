"""The GPU report: every benchmark section in one command, resumable across runs.

    python -m experiments.bench.gpu_report [--only A,B] [--time-budget SECONDS] [--quick]
        [--out benchmarks] [--force] [--stop-after FACTOR]

Sections (:data:`SECTIONS`, in this order) run one at a time, each in its own Python process
(``python -m <module> --out benchmarks/<device-slug> [--quick]``), so that a crash, an
out-of-memory error or a hang in one leaves the others running and every section starts
with the whole accelerator. Each writes ``<section>.json`` (and a PNG where cheap) as soon as
it finishes. A section whose ``<section>.json`` is already there (and complete: not stopped
early, not run without its peer library) is skipped, so running the report again over the
same folder finishes what an earlier run could not. A failed section leaves
``<section>.error.json`` (exit status, whether it was stopped, the last lines of its
output); a section that cannot run here (a peer library or a learner is missing) leaves
``<section>.skipped.json``. Neither blocks a later retry.

Every section has an expected time (``expected_s``: seconds on one H100). ``--time-budget``
bounds the whole run: a section is not started when less than half its expected time is
left (a section that runs in units, ``unit_s``: less than its shortest unit; recorded as
skipped for time; shorter sections after it still run) and is stopped when the budget runs
out. The deadline goes to each section as ``JAXRL_BENCH_DEADLINE`` (Unix seconds), so a
section made of units does not start a unit that cannot finish before it. A section is also stopped after ``--stop-after`` times its expected time
(default 4; a hang, or a device much slower than an H100). The *resumable* sections write
their finished rows as they go and the next run continues them instead of starting over.
``report.json`` in the device folder lists what each run did. At the end the Markdown tables
in ``docs/*.md`` are regenerated from the JSON (:mod:`experiments.bench.make_tables`).

``--quick`` runs every section on the CPU with tiny sizes (the test suite does this), so a
GPU run never fails on a typo.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import datetime
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from experiments.bench.common import (
    DEADLINE_ENV,
    REPORT_COMMAND_ENV,
    command_line,
    have,
    portable,
    quick_xla_flags,
    slugify,
    write_json,
)


@dataclasses.dataclass(frozen=True)
class Section:
    name: str
    module: str  # run as ``python -m module --out DIR [--quick]``
    expected_s: int  # expected seconds on one H100 (the time budget plans with it)
    about: str
    resumable: bool = False  # writes rows as it goes; a later run continues them
    estimate: bool = False  # expected_s not yet measured in one run of the whole section
    env: tuple[tuple[str, str], ...] = ()  # extra environment variables of its process
    unit_s: int | None = None  # resumable in units: the shortest unit's expected seconds


# expected_s: the section's time in the committed H100 runs (benchmarks/nvidia-h100-80gb-hbm3,
# report.json), rounded up; an estimate where no run did the whole section at once.
SECTIONS: tuple[Section, ...] = (
    Section("rejax_ppo", "experiments.bench.vs_rejax_ppo", 170,
            "PPO 500k steps on CartPole-v1 vs rejax at 1/16/256/1024 seeds; kernel counts",
            resumable=True),
    Section("rejax_dqn", "experiments.bench.vs_rejax_dqn", 600,
            "DQN 100k steps on CartPole-v1 vs rejax at 1/16/256/1024 seeds; kernel counts",
            resumable=True, estimate=True),
    Section("pqn", "experiments.bench.pqn", 45,
            "PQN vs DQN vs PPO: wall-clock to a greedy 475 on CartPole-v1, 16 seeds"),
    Section("tabular", "experiments.bench.tabular", 30,
            "tabular Q-learning steps/s at 1..131072 seeds vs a NumPy loop"),
    Section("workflow", "experiments.bench.workflow", 90,
            "segments + progress overhead vs the fused program; compile-cache relaunch",
            # it launches `jaxrl train` processes while holding the device itself
            env=(("XLA_PYTHON_CLIENT_PREALLOCATE", "false"),)),
    Section("mjx_ppo_ant", "experiments.bench.mjx_ppo_ant", 1550,
            "PPO Ant at brax's 50M budget: 5 jaxrl seeds in one program vs 5 brax runs",
            resumable=True, estimate=True, unit_s=60),
    Section("mjx_seeds", "experiments.bench.mjx_seeds", 85,
            "8 seeds of Ant PPO in one program vs 1 seed (wall-clock)"),
    Section("vi_unroll", "experiments.bench.vi_unroll", 10,
            "value iteration with unroll: one large dense MDP vs NumPy"),
    Section("mjx_ppo_humanoid", "experiments.bench.mjx_ppo_humanoid", 2650,
            "PPO Humanoid at brax's 50M budget: 5 jaxrl seeds in one program vs 5 brax runs",
            resumable=True, estimate=True, unit_s=100),
    Section("mjx_sac", "experiments.bench.mjx_sac", 2600,
            "SAC Hopper at brax's published budget: 5 jaxrl seeds in one program vs 5 brax runs",
            resumable=True, estimate=True, unit_s=60),
    Section("mjx_sac_walker2d", "experiments.bench.mjx_sac_walker2d", 2600,
            "SAC Walker2d at brax's published budget: 5 jaxrl seeds in one program vs 5 brax runs",
            resumable=True, estimate=True, unit_s=60),
    Section("compile_cost", "experiments.bench.compile_cost", 240,
            "compile time per program (CartPole PPO, MJX Ant PPO); three CLI launches",
            estimate=True, env=(("XLA_PYTHON_CLIENT_PREALLOCATE", "false"),)),
    Section("dp_solvers", "experiments.bench.dp_solvers", 90,
            "DP solvers to an eps-optimal policy; S = 2^24; sparse vs dense with unroll"),
    Section("dp_amg", "experiments.bench.dp_amg", 420,
            "AMG-preconditioned iPI from the uniform policy vs VI / Anderson VI / iPI: 1024^2 and "
            "4096^2 grids, Garnet, the largest sparse MDP that fits", estimate=True),
    Section("suite", "experiments.bench.suite", 200,
            "classic-control suite, every agent, 16 seeds"),
    Section("mjx_env", "experiments.bench.mjx_env", 180,
            "raw and wrapped MJX env steps/s at 4096 envs, Ant and Humanoid, vs brax"),
    Section("mjx_env_batch", "experiments.bench.mjx_env_batch", 2600,
            "MJX env steps/s against the batch size (1,024-131,072), Ant and Humanoid, vs brax",
            resumable=True, estimate=True, unit_s=40),
)  # fmt: skip
BY_NAME = {s.name: s for s in SECTIONS}
QUICK_EXPECTED_S = 300  # per section in --quick mode (CPU compile times dominate)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="CPU, tiny sizes (smoke run)")
    p.add_argument("--out", type=Path, default=Path("benchmarks"), help="root of device folders")
    p.add_argument("--only", default=None, help="comma-separated sections (default: all)")
    p.add_argument("--time-budget", type=float, default=float("inf"), help="seconds, whole run")
    p.add_argument("--stop-after", type=float, default=4.0, metavar="FACTOR",
                   help="stop a section after FACTOR x its expected time (0: never)")  # fmt: skip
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
    if args.stop_after < 0:
        raise SystemExit("--stop-after must be >= 0 (0: never stop a section)")
    return args


def child_env(quick: bool, command: str | None = None) -> dict[str, str]:
    """The sections' environment: the checkout on ``PYTHONPATH``, the report's ``command``
    (recorded in each section's JSON); ``--quick``: the CPU backend and, since the backend is
    the CPU, the quick CPU compiler flags."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop(DEADLINE_ENV, None)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(x for x in (root, env.get("PYTHONPATH", "")) if x)
    if command is not None:
        env[REPORT_COMMAND_ENV] = command
    if quick:  # the CPU backend, hence its quick compiler flags
        env["JAX_PLATFORMS"] = "cpu"
        flags = quick_xla_flags(env["JAX_PLATFORMS"])
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {flags}".strip()
    return env


def detect_slug(env: dict[str, str]) -> str:
    """Device slug, asked of a child process (the parent never holds the accelerator)."""
    code = "import jax; print(jax.devices()[0].device_kind)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"cannot initialise JAX:\n{out.stderr[-2000:]}")
    return slugify(out.stdout.strip().splitlines()[-1])


def run_section(
    section: Section, folder: Path, quick: bool, timeout: float | None, env: dict[str, str]
) -> dict:
    """Run one section in a subprocess (stopped after ``timeout`` seconds; None: never);
    stream its output; record errors."""
    args = ["-m", section.module, "--out", str(folder)] + (["--quick"] * quick)
    cmd = [sys.executable, *args]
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
    except KeyboardInterrupt:  # the section runs in a session of its own: stop it as well
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    reader.join(timeout=10)
    elapsed = time.perf_counter() - t0
    status = outcome(folder, section.name, proc.returncode)
    error_path = folder / f"{section.name}.error.json"
    if status == "error":
        write_json(error_path, {
            "section": section.name, "command": shlex.join(["python", *map(portable, args)]),
            "returncode": proc.returncode, "timed_out": timed_out, "timeout_s": timeout,
            "elapsed_s": elapsed, "output_tail": [scrub_paths(x) for x in tail],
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


def scrub_paths(text: str) -> str:
    """``text`` (a line of a section's output) without the folders of this machine: the
    current directory becomes ``.``, the Python installation ``<python>``, the home ``~``."""
    for path, name in ((Path.cwd(), "."), (Path(sys.prefix), "<python>"),
                       (Path(sys.base_prefix), "<python>"), (Path.home(), "~")):  # fmt: skip
        if str(path) not in ("", "/"):
            text = text.replace(str(path), name)
    return text


def section_timeout(section: Section, left: float, quick: bool, stop_after: float) -> float | None:
    """Seconds a section may run: what is left of the budget, and at most ``stop_after`` x its
    expected time (0: no such limit); None when neither bounds it."""
    expected = QUICK_EXPECTED_S if quick else section.expected_s
    limit = min(left, stop_after * expected if stop_after > 0 else math.inf)
    return None if math.isinf(limit) else limit


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    args.started = datetime.datetime.now(datetime.UTC).isoformat()
    args.command = command_line(argv, "experiments.bench.gpu_report")
    start = time.perf_counter()
    env = child_env(args.quick, args.command)
    slug = "cpu" if args.quick else detect_slug(env)  # --quick: JAX_PLATFORMS=cpu (child_env)
    folder = args.out / slug
    folder.mkdir(parents=True, exist_ok=True)
    print(f"device folder {folder}; sections: {', '.join(s.name for s in args.sections)}")
    log: list[dict] = []
    for section in args.sections:
        done = folder / f"{section.name}.json"
        left = args.time_budget - (time.perf_counter() - start)
        expected = QUICK_EXPECTED_S if args.quick else section.expected_s
        if finished(done) and not args.force:
            entry = {"section": section.name, "status": "present"}
        elif not have(section.module):
            write_json(folder / f"{section.name}.skipped.json",
                       {"section": section.name, "skipped": f"no module {section.module}"})  # fmt: skip
            entry = {"section": section.name, "status": "skipped", "why": "module missing"}
        elif left < (section.unit_s if section.unit_s and not args.quick else 0.5 * expected):
            entry = {"section": section.name, "status": "skipped_for_time", "left_s": left}
        else:
            timeout = section_timeout(section, left, args.quick, args.stop_after)
            limit = "" if timeout is None else f", stopped after {timeout:.0f} s"
            print(f"== {section.name} (expected {expected} s{limit}): {section.about}", flush=True)
            deadline = {} if timeout is None else {DEADLINE_ENV: str(time.time() + timeout)}
            entry = run_section(section, folder, args.quick, timeout, {**env, **deadline})
        log.append(entry)
        print(f"== {section.name}: {entry['status']}"
              + (f" in {entry['elapsed_s']:.1f} s" if "elapsed_s" in entry else ""), flush=True)  # fmt: skip
        _write_log(folder, log, args)
    if not args.no_tables:
        _tables(args)
    print(f"report done in {time.perf_counter() - start:.0f} s:")
    for e in log:
        print(f"  {e['section']:12s} {e['status']:16s} {e.get('elapsed_s', '')}")
    return log


def _write_log(folder: Path, log: list[dict], args: argparse.Namespace) -> None:
    path = folder / "report.json"
    history = json.loads(path.read_text()).get("calls", []) if path.exists() else []
    if history and history[-1].get("started") == args.started:
        history = history[:-1]  # this call's own earlier entry
    call = {"started": args.started, "command": args.command, "quick": args.quick,
            "time_budget_s": args.time_budget, "sections": log}  # fmt: skip
    write_json(path, {"calls": history + [call]})


def _tables(args: argparse.Namespace) -> None:
    """Regenerate the docs tables (:mod:`experiments.bench.make_tables`, run as a program:
    the renderer reads this module's :data:`SECTIONS`, so it is not imported here)."""
    cmd = [sys.executable, "-m", "experiments.bench.make_tables", "--bench-dir", str(args.out),
           "--docs", str(args.docs)]  # fmt: skip
    done = subprocess.run(cmd, env=child_env(False), capture_output=True, text=True)
    if done.returncode:  # the JSON is what matters; `make_tables` redoes the tables
        print(f"docs tables NOT regenerated:\n{done.stderr[-2000:]}", file=sys.stderr)
    else:
        print(f"docs tables regenerated: {done.stdout.strip() or 'no change'}")


if __name__ == "__main__":
    main()
