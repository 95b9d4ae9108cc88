"""Robustness of the classic-control suite pairs that have a target: every seed, every block.

    python -m experiments.bench.suite_robustness --out benchmarks/cpu [--quick]
        [--pairs dqn:CartPole-v1,a2c:CartPole-v1,pqn:Acrobot-v1] [--seeds 16]

A pair's mean greedy return over 16 seeds can reach its target while a few neighbouring
seeds fail together, so one 4-seed check (the suite's CPU default) then says the
configuration does not learn. Each pair (agent and env of
:mod:`experiments.classic_control.configs`, at its full budget) trains ``--seeds`` seeds
``0 .. N-1`` as one program and evaluates each final policy greedily on ``--eval-episodes``
episodes, both through :func:`experiments.classic_control.suite.run_pair` (the suite's own
seeds and evaluation). Recorded per pair: the per-seed greedy returns, their mean, the mean
of every window of ``--block`` consecutive seeds (0-3, 1-4, ...) and its minimum, the budget,
and whether the criterion holds: mean >= the pair's target and no window below the target
minus a tenth of the env's return scale (:data:`SCALE`; CartPole: mean >= 450, every window
>= 400). ``--quick``: the pairs' quick budgets, 4 seeds, 2 episodes (a smoke run of the mechanism; the numbers mean
nothing). Writes ``suite_robustness.json``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments import cli
from experiments.bench.common import with_meta, write_json
from experiments.classic_control.configs import env_steps_budget, get_entry
from experiments.classic_control.suite import run_pair
from jaxrl.workflow.runs import plain

NAME = "suite_robustness"
DEFAULT_PAIRS = "dqn:CartPole-v1,a2c:CartPole-v1,pqn:Acrobot-v1"
# The return scale of each env (its episode length in steps: CartPole's best return, Acrobot's
# and MountainCar's worst); a window may fall a tenth of it below the target.
SCALE = {"CartPole-v1": 500.0, "Acrobot-v1": 500.0, "MountainCar-v0": 200.0}
BLOCK_SLACK = 0.1


def block_means(per_seed: Sequence[float], block: int) -> np.ndarray:
    """Means of every ``block`` consecutive seeds: ``[S] -> [S - block + 1]`` (window ``i``
    holds seeds ``i .. i + block - 1``); ``[1]`` (the mean of all) when ``S < block``."""
    x = np.asarray(per_seed, dtype=np.float64)
    if x.size < block:
        return x.mean(keepdims=True)
    return np.convolve(x, np.ones(block) / block, mode="valid")


def criterion(per_seed: Sequence[float], target: float, floor: float, block: int) -> dict[str, Any]:
    """The robustness verdict of one pair's per-seed returns: ``mean >= target`` and every
    window of ``block`` consecutive seeds at or above ``floor``."""
    blocks = block_means(per_seed, block)
    mean = float(np.mean(per_seed))
    worst = int(np.argmin(blocks))
    return {
        "mean": mean,
        "block_means": blocks.tolist(),
        "min_block_mean": float(blocks[worst]),
        "min_block_seeds": [worst, worst + min(block, len(per_seed)) - 1],
        "mean_ok": mean >= target,
        "blocks_ok": bool(blocks[worst] >= floor),
        "robust": bool(mean >= target and blocks[worst] >= floor),
    }


def parse_pairs(text: str) -> list[tuple[str, str]]:
    """``"dqn:CartPole-v1,a2c:CartPole-v1"`` -> ``[("dqn", "CartPole-v1"), ...]``; every
    pair must be in the suite and have a target."""
    pairs = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        agent, sep, env = item.partition(":")
        if not sep:
            raise ValueError(f"--pairs: {item!r} is not AGENT:ENV")
        entry = get_entry(agent, env)
        if entry.target is None or env not in SCALE:
            raise ValueError(f"--pairs: ({agent}, {env}) has no target to check")
        pairs.append((agent, env))
    if not pairs:
        raise ValueError("--pairs: no pair given")
    return pairs


def run_one(agent: str, env: str, seeds: int, quick: bool, episodes: int, block: int) -> dict:
    entry = get_entry(agent, env)
    result = run_pair(entry, seeds, quick, episodes)
    per_seed = result.values["eval_return"].mean(axis=1)  # [S]
    floor = entry.target - BLOCK_SLACK * SCALE[env]
    return {
        "agent": agent,
        "env": env,
        "seeds": seeds,
        "budget": env_steps_budget(entry.get(quick)),
        "config": {type(result.config).__name__: plain(dataclasses.asdict(result.config))},
        "eval_episodes": episodes,
        "target": entry.target,
        "block": block,
        "block_floor": floor,
        "per_seed": per_seed.tolist(),
        **criterion(per_seed, entry.target, floor, block),
        "wall_s": round(result.wall_seconds, 1),
        "compile_s": round(result.compile_seconds, 1),
    }


def main(argv: list[str] | None = None) -> dict:
    p = cli.parser(
        __doc__,
        __spec__.name,
        out=cli.REQUIRED,
        quick="quick budgets, 4 seeds, 2 episodes (smoke run)",
    )
    p.add_argument("--pairs", default=DEFAULT_PAIRS, help=f"AGENT:ENV,... ({DEFAULT_PAIRS})")
    p.add_argument("--seeds", type=int, default=None, help="seeds per pair (16; --quick 4)")
    p.add_argument("--eval-episodes", type=int, default=None, help="greedy episodes (32; 2)")
    p.add_argument("--block", type=int, default=4, help="consecutive seeds per window")
    a = p.parse_args(argv)
    try:
        pairs = parse_pairs(a.pairs)
    except ValueError as e:
        p.error(str(e))
    seeds = a.seeds or (4 if a.quick else 16)
    episodes = a.eval_episodes or (2 if a.quick else 32)
    t0 = time.perf_counter()
    rows = []
    for agent, env in pairs:
        rows.append(run_one(agent, env, seeds, a.quick, episodes, a.block))
        r = rows[-1]
        print(
            f"{agent:>4} {env:<12} mean {r['mean']:7.1f}  min block {r['min_block_mean']:7.1f}"
            f"  robust {r['robust']}  ({r['wall_s']} s)",
            flush=True,
        )
    result = {"rows": rows, "robust": all(r["robust"] for r in rows)}
    write_json(
        a.out / f"{NAME}.json", with_meta(NAME, a.quick, time.perf_counter() - t0, result, argv)
    )
    return result


if __name__ == "__main__":
    main()
