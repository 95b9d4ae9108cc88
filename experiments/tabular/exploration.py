"""epsilon-greedy vs Boltzmann (softmax) exploration: Q-learning on cliff walking.

Q-learning (alpha 0.5, Q = 0, 500 episodes) with epsilon-greedy exploration over a grid of
epsilon and with Boltzmann exploration over a grid of temperatures, each grid one
``jaxrl.workflow.sweep`` over ``parameter x seeds``. Boltzmann explores in proportion to the value
estimates, so once the cliff's -100 is learned it is almost never tried again, while
epsilon-greedy keeps stepping off the edge with probability about epsilon / 4.

Left: learning curves (10-episode moving average) of epsilon 0.1 (the book's setting), the
best epsilon and the best temperature. Right: mean online return over all episodes and over
the last 100, against epsilon / temperature. Bands: 95% bootstrap CIs over runs.

    python -m experiments.tabular.exploration [--seeds 100]
"""

from __future__ import annotations

import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, cliff_walking
from experiments import cli
from experiments.tabular.common import (
    COLORS,
    Timer,
    band,
    save_outputs,
    smooth,
    summarize,
)
from jaxrl.tabular import TabularConfig, make_train
from jaxrl.workflow.sweep import config_fn, run_sweep

NAME = "tabular_exploration"
EPSILONS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3)
TEMPERATURES = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0)


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=100)
    p.add_argument("--num-episodes", type=int, default=500)
    args = p.parse_args(argv)
    env = TabularEnv(cliff_walking(), max_steps_in_episode=10_000)
    base = TabularConfig(alpha=0.5, num_episodes=args.num_episodes)
    families = {
        "epsilon": ("epsilon-greedy", dataclasses.replace(base, epsilon=0.1), EPSILONS),
        "temperature": ("Boltzmann", dataclasses.replace(base, temperature=1.0), TEMPERATURES),
    }
    returns = {}
    for field, (label, cfg, values) in families.items():
        fn = config_fn(lambda c: make_train(c, env, env.default_params), cfg)
        with Timer(f"{label}: {len(values)} values x {args.seeds} runs"):
            res = run_sweep(fn, {field: values}, args.seeds, chunk_size=args.seeds)
        returns[field] = np.asarray(res.values.episode_returns)  # [value, seed, E]

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 4.5))
    episodes = np.arange(1, args.num_episodes + 1)
    summary = {"num_seeds": args.seeds, "num_episodes": args.num_episodes}
    table = {}
    for i, (field, (label, _, values)) in enumerate(families.items()):
        overall = summarize(returns[field].mean(-1), axis=1)
        late = summarize(returns[field][..., -100:].mean(-1), axis=1)
        band(ax1, values, overall, f"{label}: all episodes", COLORS[i], marker="o")
        band(ax1, values, late, f"{label}: last 100", COLORS[i], marker="s", ls="--")
        best = int(np.argmax(overall.mean))
        summary[field] = {
            "values": values,
            "mean_return_all": overall.mean,
            "mean_return_last100": late.mean,
            "ci_all": [overall.ci_low, overall.ci_high],
            "best": values[best],
        }
        table[f"{field}"] = np.asarray(values)
        table[f"{field}_mean_all"], table[f"{field}_mean_last100"] = overall.mean, late.mean
        print(f"{label:15s} {field:11s} " + " ".join(f"{v:7g}" for v in values))
        print(f"{'':15s} {'all':11s} " + " ".join(f"{x:7.1f}" for x in overall.mean))
        print(f"{'':15s} {'last 100':11s} " + " ".join(f"{x:7.1f}" for x in late.mean))
        shown = {best} | ({EPSILONS.index(0.1)} if field == "epsilon" else set())
        for j in sorted(shown):
            agg = summarize(smooth(returns[field][j], 10), axis=0)
            name = "eps" if field == "epsilon" else "T"
            ls = "-" if j == best else ":"
            band(ax0, episodes, agg, f"{label} {name}={values[j]}", COLORS[i], ls=ls)
    ax0.set_ylim(-120, 0)
    ax0.set_xlabel("Episodes")
    ax0.set_ylabel("Sum of rewards during episode")
    ax0.set_title(f"Q-learning on cliff walking, alpha 0.5 ({args.seeds} runs, 95% CI)")
    ax0.legend(loc="lower right", fontsize=8)
    ax1.set_xscale("log")
    ax1.set_ylim(-150, 0)
    ax1.set_xlabel("epsilon (epsilon-greedy)  /  temperature (Boltzmann)")
    ax1.set_ylabel("Mean sum of rewards per episode")
    ax1.set_title("Sensitivity to the exploration parameter")
    ax1.legend(fontsize=8)
    save_outputs(NAME, args.out, fig, summary, {"sensitivity": table})


if __name__ == "__main__":
    main()
