"""Why DDPG, TD3 and SAC do not solve MountainCarContinuous-v0, and which exploration
settings change that.

    python -m experiments.bench.mcc_exploration --out benchmarks/cpu [--quick]

MountainCarContinuous pays ``-0.1 a^2`` per step and ``+100`` at the goal: a learner that
never reaches the goal learns to stand still (return about 0). For each of DDPG, TD3 and SAC
this trains the classic-control suite's entry (``experiments.classic_control.configs``) as
it is and the variants of :data:`VARIANTS` (its config with a few fields replaced: more
action noise, a longer uniform-random warm-up, observation normalisation, a fixed SAC
temperature), each with ``--seeds`` seeds in one ``jit(vmap(train))`` program and a greedy
evaluation of every seed's final policy inside it
(:func:`experiments.classic_control.suite.run_pair`). Every variant uses options the
learners already have; none changes a learner.

Recorded per variant (one row each, written after every variant): the fields replaced, the
per-seed greedy return (mean over ``--eval-episodes`` episodes) and its mean, how many seeds
reached the goal in some training episode (only the goal gives a positive return: the action
cost of a whole episode is at most 99.9) and the env step where each first did, and how many
seeds' greedy policies solve the task (return > 90, Gymnasium's threshold). ``--quick``: the
suite's entries only, 2 seeds, 600 env steps (a smoke run; the numbers mean nothing).
Writes ``mcc_exploration.json``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from experiments import cli
from experiments.bench.common import with_meta, write_json

NAME = "mcc_exploration"
ENV = "MountainCarContinuous-v0"
AGENTS = ("ddpg", "td3", "sac")
SOLVED = 90.0  # Gymnasium's reward threshold of MountainCarContinuous-v0

# (variant, fields replaced in the suite entry's config), per agent; "suite" is the entry.
_DETERMINISTIC = (
    ("suite", {}),
    ("noise 2.0", {"exploration_noise": 2.0}),
    ("noise 2.0, 100k steps", {"exploration_noise": 2.0, "total_timesteps": 100_000}),
    ("warm-up 25k", {"learning_starts": 25_000}),
    ("obs norm", {"normalize_observations": True}),
)
VARIANTS: dict[str, tuple[tuple[str, dict[str, Any]], ...]] = {
    "ddpg": _DETERMINISTIC,
    "td3": _DETERMINISTIC,
    "sac": (
        ("suite", {}),
        ("alpha 0.1 fixed", {"autotune": False, "init_alpha": 0.1}),
        ("alpha 1.0 fixed", {"autotune": False, "init_alpha": 1.0}),
        ("warm-up 25k", {"learning_starts": 25_000}),
        ("obs norm", {"normalize_observations": True}),
    ),
}
QUICK_STEPS = 600


def exploration(config: Any) -> str:
    """The config's exploration setting in words: Gaussian noise std or SAC's temperature."""
    if hasattr(config, "exploration_noise"):
        return f"noise std {config.exploration_noise:g}"
    return "alpha auto" if config.autotune else f"alpha {config.init_alpha:g} fixed"


def goal_steps(env_steps: np.ndarray, returns: np.ndarray) -> list[int | None]:
    """Per seed, the env steps at the end of the first update whose training episodes
    reached the goal (mean return > 0), or None; ``[S, U]`` curves of ``run_pair``."""
    hit = returns > 0.0  # NaN (no episode ended) compares False
    return [
        int(env_steps[s, np.argmax(hit[s])]) if hit[s].any() else None for s in range(hit.shape[0])
    ]


def run_variant(
    agent: str, variant: str, changes: dict, seeds: int, quick: bool, eval_episodes: int
) -> dict:
    """Train and greedily evaluate one variant; its row of the JSON."""
    from experiments.classic_control.configs import get_entry
    from experiments.classic_control.suite import run_pair

    entry = get_entry(agent, ENV)
    config = dataclasses.replace(entry.config, **changes)
    if quick:
        config = dataclasses.replace(
            config, total_timesteps=QUICK_STEPS, learning_starts=QUICK_STEPS // 3
        )
    entry = dataclasses.replace(entry, config=config, quick=config)
    result = run_pair(entry, seeds, quick, eval_episodes)
    per_seed = result.values["eval_return"].mean(axis=1)  # [S]
    first_goal = goal_steps(result.values["env_steps"], result.values["episode_return"])
    return {
        "agent": agent,
        "variant": variant,
        "exploration": exploration(config),
        "learning_starts": config.learning_starts,
        "obs_norm": config.normalize_observations,
        "budget": int(result.env_steps.max()),
        "seeds": seeds,
        "goal_in_training": sum(s is not None for s in first_goal),
        "solved": int(np.sum(per_seed > SOLVED)),
        "mean_return": round(float(per_seed.mean()), 2),
        # not in the table (experiments/bench/make_tables.py shows the first 10 scalar fields):
        "changes": changes,
        "per_seed_return": [round(float(x), 2) for x in per_seed],
        "first_goal_env_steps": first_goal,
        "gamma": config.gamma,
        "timing_s": {
            "run": round(result.run_seconds, 1),
            "compile": round(result.compile_seconds, 1),
        },
    }


def main(argv: list[str] | None = None) -> dict:
    p = cli.parser(
        __doc__,
        __spec__.name,
        out=cli.REQUIRED,
        seeds=4,
        quick="suite entries only, 2 seeds, 600 steps (CPU smoke run)",
    )
    p.add_argument("--eval-episodes", type=int, default=8, help="greedy episodes per seed")
    p.add_argument("--agents", nargs="+", choices=AGENTS, default=list(AGENTS))
    a = p.parse_args(argv)
    import jax

    jax.config.update("jax_default_matmul_precision", "highest")
    seeds = 2 if a.quick else a.seeds
    path = a.out / f"{NAME}.json"
    t0 = time.perf_counter()
    rows: list[dict] = []
    plan = [
        (agent, v, c)
        for agent in a.agents
        for v, c in VARIANTS[agent]
        if not a.quick or v == "suite"
    ]
    for agent, variant, changes in plan:
        rows.append(run_variant(agent, variant, changes, seeds, a.quick, a.eval_episodes))
        print({k: v for k, v in rows[-1].items() if k != "changes"}, flush=True)
        partial = {"env": ENV, "solved_threshold": SOLVED, "rows": rows, "complete": False}
        write_json(path, with_meta(NAME, a.quick, time.perf_counter() - t0, partial, argv))
    result = {"env": ENV, "solved_threshold": SOLVED, "rows": rows, "complete": True}
    write_json(path, with_meta(NAME, a.quick, time.perf_counter() - t0, result, argv))
    return result


if __name__ == "__main__":
    main()
