"""PQN's targets on the classic-control tasks (greedy evaluation, >= 4 seeds in one program).

For each env the suite's tuned PQN config (:mod:`experiments.classic_control.configs`) trains
``--seeds`` seeds as one ``jit(vmap)`` program and evaluates every seed's final greedy
policy on ``--eval-episodes`` episodes inside it (the classic-control suite's
:func:`~experiments.classic_control.suite.run_pair`). Prints mean and min over seeds against
the target and writes everything to ``--out`` (JSON).

    python -m experiments.classic_control.pqn_targets                        # 4 seeds, all three envs
    python -m experiments.classic_control.pqn_targets --envs CartPole-v1 --seeds 16
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import jax

from experiments import cli
from experiments.classic_control.configs import select
from experiments.classic_control.suite import run_pair, summarize
from jaxrl.workflow.runs import write_json

ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0")


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    p = cli.parser(
        __doc__,
        __spec__.name,
        out="benchmarks/cpu/pqn_targets.json",
        quick="the suite's small budgets",
        seeds=4,
    )
    p.add_argument("--envs", nargs="+", default=list(ENVS))
    p.add_argument("--eval-episodes", type=int, default=32)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = p.parse_args(argv)
    if args.seeds < 1 or args.eval_episodes < 1:
        p.error("--seeds and --eval-episodes must be >= 1")
    device = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    print(f"PQN targets: {args.seeds} seeds, on {device}", flush=True)
    pairs = {}
    t0 = time.perf_counter()
    for entry in select(["pqn"], args.envs):
        s = summarize(run_pair(entry, args.seeds, args.quick, args.eval_episodes))
        ev = s["eval"]
        pairs[entry.env] = s
        print(
            f"  {entry.env:<16} eval mean {ev['mean']:8.1f}  min {ev['min']:8.1f}  "
            f"target {entry.target:g} {'met' if s['reached_target'] else 'MISSED'}  "
            f"({s['env_steps']:,} steps, wall {s['wall_seconds']:.0f}s incl. compile "
            f"{s['compile_seconds']:.0f}s)",
            flush=True,
        )
    result = {
        "command": " ".join([p.prog, *argv]),
        "num_seeds": args.seeds,
        "budget": "quick" if args.quick else "full",
        "device": device,
        "total_seconds": time.perf_counter() - t0,
        "cpu_count": os.cpu_count(),
        "load_average_1min_at_end": os.getloadavg()[0],  # other jobs sharing the CPU
        "pairs": pairs,
    }
    out = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, result)
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
