"""Sutton & Barto (2018) Example 6.7 (Figure 6.5): maximization bias, Q-learning vs Double
Q-learning.

A has two actions (``action_mask``), B has 10, each ending with a reward from N(-0.1, 1)
(8 equally likely atoms, see ``envs.tabular.maximization_bias``). epsilon-greedy 0.1,
alpha 0.1, 300 episodes. A "left" action from A is an episode of two steps. Plot: % left
actions from A per episode (mean over runs, 95% bootstrap band) and the optimal 5%
(epsilon / 2).

    python -m experiments.tabular.max_bias [--seeds 2000]
"""

from __future__ import annotations

import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, maximization_bias, maximization_bias_action_mask
from experiments import cli
from experiments.tabular.common import COLORS, Timer, band, save_outputs, summarize
from jaxrl.tabular import TabularConfig, make_train
from jaxrl.workflow.sweep import config_fn, run_sweep

NAME = "tabular_max_bias"
ALGORITHMS = {"q_learning": "Q-learning", "double_q_learning": "Double Q-learning"}


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=2000)
    p.add_argument("--num-episodes", type=int, default=300)
    args = p.parse_args(argv)
    env = TabularEnv(maximization_bias(num_b_actions=10), max_steps_in_episode=10)
    base = TabularConfig(
        alpha=0.1,
        epsilon=0.1,
        num_episodes=args.num_episodes,
        action_mask=maximization_bias_action_mask(10),
    )
    fig, ax = plt.subplots(figsize=(7, 4.5))
    episodes = np.arange(1, args.num_episodes + 1)
    summary = {"num_seeds": args.seeds, "num_episodes": args.num_episodes}
    table = {"episode": episodes}
    for i, (alg, label) in enumerate(ALGORITHMS.items()):
        fn = config_fn(
            lambda c: make_train(c, env, env.default_params),
            dataclasses.replace(base, algorithm=alg),
        )
        with Timer(f"{label}: {args.seeds} runs"):
            out = run_sweep(fn, None, args.seeds, chunk_size=args.seeds).values
        left = 100.0 * (np.asarray(out.episode_lengths) == 2)  # [seed, E]
        agg = summarize(left, axis=0, num_resamples=1000)
        band(ax, episodes, agg, label, COLORS[i])
        table[f"{alg}_left_pct"], table[f"{alg}_ci_low"] = agg.mean, agg.ci_low
        table[f"{alg}_ci_high"] = agg.ci_high
        peak = int(agg.mean.argmax())
        last = summarize(left[:, -50:].mean(1), axis=0)
        summary[alg] = {
            "peak_left_pct": agg.mean[peak],
            "peak_episode": peak + 1,
            "left_pct_last50": last.mean,
            "left_pct_last50_ci": [last.ci_low, last.ci_high],
        }
        print(
            f"{label:18s} % left from A: peak {agg.mean[peak]:.1f}% at episode {peak + 1}, "
            f"episodes {args.num_episodes - 49}-{args.num_episodes}: {last.mean:.2f}% "
            f"[{last.ci_low:.2f}, {last.ci_high:.2f}] (optimal 5%)"
        )
    ax.axhline(5.0, color="k", ls="--", lw=1, label="optimal (5%)")
    ax.set_ylim(0, 100)
    ax.set_xlabel("Episodes")
    ax.set_ylabel("% left actions from A")
    ax.set_title(f"Example 6.7 (eps 0.1, alpha 0.1; {args.seeds} runs, 95% CI)")
    ax.legend()
    save_outputs(NAME, args.out, fig, summary, {"left_actions": table})


if __name__ == "__main__":
    main()
