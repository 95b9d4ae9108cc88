"""Why jaxrl's PPO returns less than rejax's at rejax's CartPole settings: a study.

Trains ``--seeds`` seeds (one program per variant) of jaxrl's PPO at rejax's settings
(:func:`experiments.bench.vs_rejax.ppo_config`, 500k steps) with each optimiser variant of
:data:`experiments.bench.vs_rejax.PPO_VARIANTS`, and rejax's PPO, and evaluates every final
policy with the same evaluator (``jaxrl.evaluate`` on jaxrl's CartPole-v1, 128 episodes, greedy
and sampled). Writes ``<out>/ppo_schemes.json``; not part of the GPU report (it runs on a CPU
in about 2-3 minutes per variant at 8 seeds).

    python -m experiments.bench.ppo_schemes --out benchmarks/cpu --seeds 8
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np

from experiments.bench.common import have, meta, write_json
from experiments.bench.vs_rejax import EVAL_EPISODES, STEPS, ours, peer, ppo_variants


def evaluate_variant(fn, seeds: int) -> dict:
    keys = jax.random.split(jax.random.key(1), seeds)
    t0 = time.perf_counter()
    out = jax.block_until_ready(jax.jit(jax.vmap(fn))(keys))
    row = {"seeds": seeds, "wall_s": time.perf_counter() - t0}
    for k, v in out.items():
        v = np.asarray(v, np.float64)
        row[f"{k}_mean"] = float(v.mean())
        row[f"{k}_stderr"] = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else None
        row[k] = v.round(1).tolist()
    return row


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--steps", type=int, default=STEPS["ppo"])
    p.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    variants = [("default", {})] + [
        (",".join(f"{k}={v}" for k, v in o.items()), o) for o in ppo_variants()
    ]
    rows = []
    for name, overrides in variants:
        rows.append({"lib": "jaxrl", "variant": name,
                     **evaluate_variant(ours("ppo", args.steps, args.episodes, **overrides),
                                        args.seeds)})  # fmt: skip
        print(name, rows[-1]["greedy_mean"], flush=True)
    if have("rejax"):
        rows.append({"lib": "rejax", "variant": "rejax",
                     **evaluate_variant(peer("ppo", args.steps, args.episodes), args.seeds)})  # fmt: skip
    result = {**meta("ppo_schemes", False, time.perf_counter() - t0), "steps": args.steps,
              "eval_episodes": args.episodes, "rows": rows}  # fmt: skip
    result["command"] = f"python -m experiments.bench.ppo_schemes --seeds {args.seeds}"
    write_json(args.out / "ppo_schemes.json", result)
    return result


if __name__ == "__main__":
    main()
