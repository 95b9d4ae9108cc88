"""Sutton & Barto (2018) Figure 6.3: interim and asymptotic performance of TD control on
cliff walking as a function of alpha.

SARSA, Expected SARSA and Q-learning, epsilon-greedy 0.1, alpha in 0.1 .. 1.0, one sweep per
method over ``alpha x seeds`` (``jaxrl.workflow.sweep``). Interim: mean return of the first 100
episodes; asymptotic: mean return of the last half of ``--num-episodes`` episodes (the book
averages 100,000 episodes over 10 runs; here 1,000 episodes over 100 runs by default, so
the "asymptotic" curves are those of episodes 501-1000). Bands: 95% bootstrap CIs over runs.

    python -m experiments.tabular.td_control_alpha [--seeds 100 --num-episodes 1000]
"""

from __future__ import annotations

import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, cliff_walking
from experiments import cli
from experiments.tabular.common import COLORS, Timer, band, save_outputs, summarize
from jaxrl.tabular import TabularConfig, make_train
from jaxrl.workflow.sweep import config_fn, run_sweep

NAME = "tabular_td_control_alpha"
ALPHAS = tuple(round(0.1 * i, 1) for i in range(1, 11))
ALGORITHMS = {"sarsa": "Sarsa", "expected_sarsa": "Expected Sarsa", "q_learning": "Q-learning"}
MARKERS = {"sarsa": "v", "expected_sarsa": "x", "q_learning": "s"}


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=100)
    p.add_argument("--num-episodes", type=int, default=1000)
    p.add_argument("--interim", type=int, default=100, help="episodes of the interim average")
    args = p.parse_args(argv)
    env = TabularEnv(cliff_walking(), max_steps_in_episode=10_000)
    base = TabularConfig(epsilon=0.1, num_episodes=args.num_episodes)
    half = args.num_episodes // 2
    fig, ax = plt.subplots(figsize=(7.5, 5))
    summary = {"num_seeds": args.seeds, "num_episodes": args.num_episodes, "alphas": ALPHAS}
    table = {"alpha": np.asarray(ALPHAS)}
    for i, (alg, label) in enumerate(ALGORITHMS.items()):
        fn = config_fn(
            lambda c: make_train(c, env, env.default_params),
            dataclasses.replace(base, algorithm=alg),
        )
        with Timer(f"{label}: {len(ALPHAS)} alphas x {args.seeds} runs"):
            # One chunk per alpha: a batch's episode loop runs until its longest episode ends,
            # so large alphas (long, erratic SARSA episodes) must not hold up the others.
            res = run_sweep(fn, {"alpha": ALPHAS}, args.seeds, chunk_size=args.seeds)
        rets = np.asarray(res.values.episode_returns)  # [alpha, seed, E]
        interim = summarize(rets[..., : args.interim].mean(-1), axis=1)
        asym = summarize(rets[..., half:].mean(-1), axis=1)
        band(ax, ALPHAS, interim, f"Interim {label}", COLORS[i], marker=MARKERS[alg], ls="--")
        band(ax, ALPHAS, asym, f"Asymptotic {label}", COLORS[i], marker=MARKERS[alg])
        summary[alg] = {
            "interim": interim.mean,
            "interim_ci": [interim.ci_low, interim.ci_high],
            "asymptotic": asym.mean,
            "asymptotic_ci": [asym.ci_low, asym.ci_high],
        }
        table[f"{alg}_interim"], table[f"{alg}_asymptotic"] = interim.mean, asym.mean
        print(f"{label:15s} interim    " + " ".join(f"{x:7.1f}" for x in interim.mean))
        print(f"{'':15s} asymptotic " + " ".join(f"{x:7.1f}" for x in asym.mean))
    print(f"{'alpha':15s}            " + " ".join(f"{a:7.1f}" for a in ALPHAS))
    ax.set_ylim(-160, 0)
    ax.set_xlabel("alpha")
    ax.set_ylabel("Sum of rewards per episode")
    ax.set_title(
        f"Figure 6.3: cliff walking, eps 0.1 (interim: first {args.interim} episodes;\n"
        f"asymptotic: episodes {half + 1}-{args.num_episodes}; {args.seeds} runs, 95% CI)",
        fontsize=10,
    )
    ax.legend(fontsize=8, loc="lower left", ncol=2)
    save_outputs(NAME, args.out, fig, summary, {"performance_vs_alpha": table})


if __name__ == "__main__":
    main()
