"""Sutton & Barto (2018) Example 6.6: SARSA vs Q-learning on cliff walking.

epsilon-greedy (0.1), alpha 0.5, Q = 0, 500 episodes. Left: sum of rewards during each
episode (mean over runs, 95% bootstrap band, each run smoothed over 10 episodes as in the
book). Right: the greedy path each method learns most often. Printed: online return of the
last 100 episodes (SARSA's above Q-learning's) and the greedy returns (Q-learning's optimal
path returns -13).

    python -m experiments.tabular.cliff_walking [--seeds 500]
"""

from __future__ import annotations

import collections
import dataclasses

import jax
import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, cliff_walking, problem_grid_info
from experiments import cli
from experiments.tabular.common import (
    COLORS,
    Timer,
    band,
    save_outputs,
    smooth,
    summarize,
)
from jaxrl.tabular import TabularConfig, greedy_rollout, make_train
from jaxrl.workflow.sweep import config_fn, run_sweep

NAME = "tabular_cliff_walking"
ALGORITHMS = {"sarsa": "SARSA", "q_learning": "Q-learning"}


def greedy_paths(env, q):
    rollout = jax.jit(jax.vmap(greedy_rollout, (None, None, 0, None, None)), static_argnums=(0, 4))
    roll = rollout(env, env.default_params, q, jax.random.key(0), 100)
    returns = np.where(np.asarray(roll.terminated), np.asarray(roll.episode_return), np.nan)
    states, lengths = np.asarray(roll.states), np.asarray(roll.length)
    paths = [tuple(st[: int(n) + 1]) for st, n in zip(states, lengths, strict=True)]
    return returns, paths


def draw_grid(ax, info, paths: dict) -> None:
    rows, cols = info.shape
    for s in info.cells_with("C"):
        r, c = info.cells[s]
        ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, color="0.75"))
    for ch in "SG":
        (s,) = info.cells_with(ch)
        r, c = info.cells[s]
        ax.text(c, r, ch, ha="center", va="center", fontsize=14, weight="bold")
    ax.text(cols / 2 - 0.5, rows - 1, "The Cliff", ha="center", va="center")
    for i, (label, (path, share)) in enumerate(paths.items()):
        rc = info.cells[np.asarray(path)] + (0.08 * (1 - 2 * i))
        ax.plot(
            rc[:, 1],
            rc[:, 0],
            "-",
            color=COLORS[i],
            lw=2,
            label=f"{label}: {len(path) - 1} steps ({100 * share:.0f}% of runs)",
        )
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_aspect("equal")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), fontsize=9)
    ax.set_title("Most common greedy path after training")


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=500)
    p.add_argument("--num-episodes", type=int, default=500)
    args = p.parse_args(argv)
    env = TabularEnv(cliff_walking(), max_steps_in_episode=10_000)
    info = problem_grid_info("cliff_walking")
    base = TabularConfig(alpha=0.5, epsilon=0.1, num_episodes=args.num_episodes)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 4.5))
    summary = {"num_seeds": args.seeds, "num_episodes": args.num_episodes}
    curves = {"episode": np.arange(1, args.num_episodes + 1)}
    modal = {}
    for i, (alg, label) in enumerate(ALGORITHMS.items()):
        cfg = dataclasses.replace(base, algorithm=alg)
        fn = config_fn(lambda c: make_train(c, env, env.default_params), cfg)
        with Timer(f"{label}: {args.seeds} runs"):
            out = run_sweep(fn, None, num_seeds=args.seeds, chunk_size=args.seeds).values
        rets = np.asarray(out.episode_returns)
        agg = summarize(smooth(rets, 10), axis=0)
        band(ax0, curves["episode"], agg, label, COLORS[i])
        curves[f"{alg}_mean"] = agg.mean
        curves[f"{alg}_ci_low"], curves[f"{alg}_ci_high"] = agg.ci_low, agg.ci_high
        online = summarize(rets[:, -100:].mean(1), axis=0)
        greedy, paths = greedy_paths(env, out.q)
        path, count = collections.Counter(paths).most_common(1)[0]
        modal[label] = (path, count / len(paths))
        summary[alg] = {
            "online_return_last100": {"mean": online.mean, "ci": [online.ci_low, online.ci_high]},
            "greedy_return_mean": float(np.nanmean(greedy)),
            "greedy_reaches_goal_fraction": float(np.mean(np.isfinite(greedy))),
            "greedy_return_minus13_fraction": float(np.mean(greedy == -13)),
            "modal_path_length": len(path) - 1,
            "modal_path_fraction": count / len(paths),
        }
        print(
            f"{label:10s} online return (last 100 episodes) {online.mean:7.2f} "
            f"[{online.ci_low:.2f}, {online.ci_high:.2f}];  greedy return: mean "
            f"{np.nanmean(greedy):.2f}, = -13 in {100 * np.mean(greedy == -13):.1f}% of runs; "
            f"most common greedy path: {len(path) - 1} steps ({100 * count / len(paths):.0f}%)"
        )
    ax0.set_ylim(-100, 0)
    ax0.set_xlabel("Episodes")
    ax0.set_ylabel("Sum of rewards during episode")
    ax0.set_title(f"Example 6.6 (eps 0.1, alpha 0.5; {args.seeds} runs, 95% CI)")
    ax0.legend(loc="lower right")
    draw_grid(ax1, info, modal)
    save_outputs(NAME, args.out, fig, summary, {"returns": curves})


if __name__ == "__main__":
    main()
