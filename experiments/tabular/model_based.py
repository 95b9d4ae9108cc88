"""Certainty-equivalence model-based control vs Q-learning: sample efficiency.

The model-based learner (``algorithm="model_based"``) counts transitions, backs up the pair
it just tried on the estimated model after every step and plans with 25 value-iteration
sweeps (``jaxrl.dp``) after every episode; Q-learning uses alpha 0.5. Both explore
epsilon-greedily (0.1) from Q = 0. After every episode the greedy policy is rolled out on the
true environment: plotted is its episode length (capped at 100 = never reaches the goal)
against the environment steps used so far (a run's last policy is held after its last
episode), on the windy gridworld (optimum 15) and cliff
walking (optimum 13). Bands: 95% bootstrap CIs over runs.

    python -m experiments.tabular.model_based [--seeds 200]
"""

from __future__ import annotations

import jax
import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, cliff_walking, windy_gridworld
from experiments import cli
from experiments.tabular.common import (
    COLORS,
    Timer,
    band,
    history_fn,
    on_grid,
    save_outputs,
    summarize,
)
from jaxrl.tabular import TabularConfig, greedy_rollout
from jaxrl.workflow.sweep import run_sweep

NAME = "tabular_model_based"
CAP = 100
PROBLEMS = {"windy_gridworld": (windy_gridworld, 15), "cliff_walking": (cliff_walking, 13)}
LEARNERS = {
    "model_based": ("model-based (certainty equivalence)", dict(planning_sweeps=25)),
    "q_learning": ("Q-learning (alpha 0.5)", dict(alpha=0.5)),
}


def first_reach(steps: np.ndarray, length: np.ndarray, optimum: int) -> np.ndarray:
    """Env steps after which the greedy policy is optimal for good (NaN if it never is)."""
    ok = length == optimum
    # Last episode index at which it was not optimal; optimal from the next one on.
    bad_after = np.where(~ok, np.arange(ok.shape[1]), -1).max(1) + 1
    out = np.full(len(steps), np.nan)
    has = bad_after < ok.shape[1]
    idx = np.flatnonzero(has)
    out[idx] = steps[idx, bad_after[idx]]
    return out


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=200)
    p.add_argument("--num-episodes", type=int, default=300)
    args = p.parse_args(argv)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
    summary = {"num_seeds": args.seeds, "num_episodes": args.num_episodes}
    tables = {}
    for ax, (pname, (factory, optimum)) in zip(axes, PROBLEMS.items(), strict=True):
        env = TabularEnv(factory(), max_steps_in_episode=100_000)
        key = jax.random.key(0)

        def greedy_length(carry, env=env, key=key):
            roll = greedy_rollout(env, env.default_params, carry.tables.q, key, CAP)
            return jax.numpy.where(roll.terminated, roll.length, CAP)

        curves, x_max = {}, 0.0
        for alg, (label, kw) in LEARNERS.items():
            cfg = TabularConfig(
                algorithm=alg,
                epsilon=0.1,
                num_episodes=args.num_episodes,
                max_episode_steps=100_000,
                **kw,
            )
            fn = history_fn(env, env.default_params, cfg, greedy_length)
            with Timer(f"{pname}, {label}: {args.seeds} runs"):
                result, hist = run_sweep(fn, None, args.seeds, chunk_size=args.seeds).values
            steps = np.asarray(result.env_steps)  # [seed, E]
            lengths = np.asarray(hist)[:, 1:]  # after each episode
            curves[alg] = (steps, lengths)
            x_max = max(x_max, np.percentile(steps[:, -1], 50))
            reach = first_reach(steps, lengths, optimum)
            done = np.isfinite(reach)
            summary[f"{pname}/{alg}"] = {
                "optimal_at_end_fraction": float(np.mean(lengths[:, -1] == optimum)),
                "steps_until_optimal_median": float(np.median(reach[done])) if done.any() else None,
                "steps_until_optimal_fraction_reached": float(done.mean()),
                "total_steps_mean": float(steps[:, -1].mean()),
            }
            print(
                f"{pname:16s} {label:36s} greedy optimal after {args.num_episodes} episodes in "
                f"{100 * np.mean(lengths[:, -1] == optimum):.0f}% of runs; optimal for good "
                f"after a median of {np.median(reach[done]) if done.any() else float('nan'):.0f}"
                f" env steps ({100 * done.mean():.0f}% of runs got there)"
            )
        grid = np.unique(np.geomspace(10, x_max, 200).astype(int))
        for i, (alg, (steps, lengths)) in enumerate(curves.items()):
            y = on_grid(steps, lengths, grid, before=CAP)
            agg = summarize(y, axis=0)
            band(ax, grid, agg, LEARNERS[alg][0], COLORS[i])
            tables[f"{pname}_{alg}"] = {
                "env_steps": grid,
                "greedy_length_mean": agg.mean,
                "ci_low": agg.ci_low,
                "ci_high": agg.ci_high,
            }
        ax.axhline(optimum, color="k", ls="--", lw=1, label=f"optimal ({optimum})")
        ax.set_xscale("log")
        ax.set_ylim(0, CAP + 5)
        ax.set_xlabel("Environment steps")
        ax.set_ylabel(f"Greedy policy's episode length (cap {CAP})")
        ax.set_title(f"{pname} ({args.seeds} runs, 95% CI)")
        ax.legend(fontsize=8)
    save_outputs(NAME, args.out, fig, summary, tables)


if __name__ == "__main__":
    main()
