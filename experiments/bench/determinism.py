"""Run-to-run reproducibility of a training program on this device, and what XLA's
deterministic GPU ops cost.

    python -m experiments.bench.determinism --out benchmarks/<device-slug> [--quick]

Each workload (PPO on CartPole-v1 at its suite settings and DQN on CartPole-v1 at its suite
settings but 100k steps, each with 16 seeds in one ``jit(vmap(train))`` program; PPO on MJX
Hopper with brax-sized batches, 4 updates) is compiled
and run ``repeats`` times in a child process, once with XLA's defaults and once with
``XLA_FLAGS=--xla_gpu_deterministic_ops=true``. ``--only`` reruns some workloads and keeps
the other rows of this device's JSON (``earlier_commands`` names what measured them).
Recorded per workload and mode: whether every
repeat's final carry equals the first's bit for bit (and the largest difference if not), the
compile time and the median steady-state time of one run. On a CPU the flag does nothing
(XLA:CPU is deterministic): ``--quick`` is a smoke run of the mechanism. Writes
``determinism.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
from typing import Any

from experiments import cli
from experiments.bench.common import quick_xla_flags, with_meta, write_json
from jaxrl.workflow.checkpoint import to_storable

NAME = "determinism"
WORKLOADS = ("ppo_cartpole", "dqn_cartpole", "ppo_hopper")
DETERMINISTIC_FLAG = "--xla_gpu_deterministic_ops=true"
MODES = {"default": "", "deterministic": DETERMINISTIC_FLAG}


def _program(workload: str, quick: bool) -> tuple[Any, Any, dict]:
    """``(jitted train over keys, keys [seeds], settings)`` of a workload."""
    import jax

    if workload in ("ppo_cartpole", "dqn_cartpole"):
        import envs
        from experiments.classic_control.configs import get_entry
        from jaxrl.algorithms import get_algorithm

        agent = workload.split("_")[0]
        entry = get_entry(agent, "CartPole-v1")
        config = entry.config
        if agent == "dqn" and not quick:  # a third of its suite budget: one update per step
            config = dataclasses.replace(config, total_timesteps=100_000)
        if quick:
            steps = getattr(config, "learning_starts", 0) + 2048  # a few updates
            config = dataclasses.replace(config, total_timesteps=steps)
        seeds = 2 if quick else 16
        env, params = envs.make("CartPole-v1")
        trainer = get_algorithm(agent).make_train(config, env, params)
        settings = {"seeds": seeds, "total_timesteps": int(config.total_timesteps)}
    else:
        import envs
        from experiments.mjx.configs import ppo_settings
        from jaxrl.agents import ppo

        brax = ppo_settings("hopper")
        num_envs, batch = (8, 8) if quick else (brax.num_envs, brax.batch_size)
        minibatches = 2 if quick else brax.num_minibatches
        steps = batch * brax.unroll_length * minibatches * (1 if quick else 4)
        brax = dataclasses.replace(
            brax,
            num_timesteps=steps,
            num_envs=num_envs,
            batch_size=batch,
            num_minibatches=minibatches,
        )
        config = brax.ppo_config()
        seeds = 1
        env, params = envs.make("hopper")
        trainer = ppo.make_train(config, env, params)
        settings = {"seeds": seeds, "total_timesteps": steps, "num_envs": num_envs}
    keys = jax.random.split(jax.random.key(0), seeds)
    return jax.jit(jax.vmap(trainer)), keys, settings


def _child(workload: str, repeats: int, quick: bool) -> dict:
    """Compile and run one workload ``repeats`` times in this process."""
    import jax
    import numpy as np

    fn, keys, settings = _program(workload, quick)
    t0 = time.perf_counter()
    compiled = fn.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    outs, times = [], []
    for _ in range(repeats + 1):  # the first call warms up (allocations), untimed
        t0 = time.perf_counter()
        carry, _ = jax.block_until_ready(compiled(keys))
        times.append(time.perf_counter() - t0)
        outs.append([np.asarray(x) for x in jax.tree.leaves(to_storable(carry))])  # keys: data
    first = outs[0]
    max_diff, equal = 0.0, True
    for other in outs[1:]:
        for a, b in zip(first, other, strict=True):
            if not np.array_equal(a, b, equal_nan=True):
                equal = False
                if np.issubdtype(a.dtype, np.floating):
                    max_diff = max(max_diff, float(np.nanmax(np.abs(a - b))))
    return {
        **settings,
        "repeats": len(outs),
        "bit_for_bit": equal,
        "max_abs_diff": max_diff,
        "compile_s": round(compile_s, 2),
        "median_s": round(float(np.median(times[1:])), 4),
    }


def _run_child(workload: str, mode: str, repeats: int, quick: bool, out: str) -> dict:
    env = dict(os.environ)
    flags = f"{quick_xla_flags(env.get('JAX_PLATFORMS'))} {MODES[mode]}".strip()
    env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {flags}".strip()
    cmd = [sys.executable, "-m", __spec__.name, "--out", out, "--child", workload]
    cmd += ["--repeats", str(repeats), *(["--quick"] if quick else [])]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["failed"])[-1][:300]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _kept_rows(path, rerun: list[str], quick: bool) -> tuple[list[dict], list[str]]:
    """Rows of an earlier run of this device's JSON (same ``--quick``) for the workloads not
    run again now, and the commands that measured them: ``--only`` adds to a record."""
    if not path.exists():
        return [], []
    previous = json.loads(path.read_text())
    if previous.get("quick") != quick:
        return [], []
    kept = [r for r in previous.get("rows", []) if r["workload"] not in rerun]
    commands = [*previous.get("earlier_commands", []), previous.get("command")] if kept else []
    return kept, commands


def main(argv: list[str] | None = None) -> dict | None:
    p = cli.parser(__doc__, __spec__.name, out=cli.REQUIRED, quick="tiny sizes (CPU smoke run)")
    p.add_argument("--child", choices=WORKLOADS, help=argparse.SUPPRESS)
    p.add_argument("--repeats", type=int, default=3, help="timed runs per workload and mode")
    p.add_argument("--only", nargs="+", choices=WORKLOADS, default=list(WORKLOADS))
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(_child(a.child, a.repeats, a.quick)), flush=True)
        return None
    t0 = time.perf_counter()
    path = a.out / f"{NAME}.json"
    rows, earlier = _kept_rows(path, a.only, a.quick)
    for workload in a.only:
        for mode in MODES:
            row = {"workload": workload, "mode": mode, "xla_flags": MODES[mode]}
            row.update(_run_child(workload, mode, a.repeats, a.quick, str(a.out)))
            rows.append(row)
            print(json.dumps(row), flush=True)
            partial = {"rows": rows, "complete": False, "earlier_commands": earlier}
            write_json(path, with_meta(NAME, a.quick, time.perf_counter() - t0, partial, argv))
    done = {r["workload"] for r in rows if "error" not in r}
    result = {"rows": rows, "complete": done >= set(WORKLOADS), "earlier_commands": earlier}
    write_json(path, with_meta(NAME, a.quick, time.perf_counter() - t0, result, argv))
    return result


if __name__ == "__main__":
    main()
