"""Sutton & Barto (2018) Example 6.2: TD(0) vs constant-alpha MC on the 5-state random walk.

Left: TD(0) (alpha 0.1) estimates after 0, 1, 10 and 100 episodes of one run, and the true
values 1/6 .. 5/6. Right: RMS error over the five states (averaged over runs) against
episodes, for TD(0) with alpha 0.05, 0.1, 0.15 and every-visit constant-alpha MC with alpha
0.01, 0.02, 0.03, 0.04; V starts at 0.5. Bands: 95% bootstrap CIs over runs.

    python -m experiments.tabular.random_walk [--seeds 1000]
"""

from __future__ import annotations

import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, random_walk
from experiments import cli
from experiments.tabular.common import (
    COLORS,
    Timer,
    band,
    history_fn,
    save_outputs,
    summarize,
)
from jaxrl.tabular import TabularConfig
from jaxrl.workflow.sweep import run_sweep

NAME = "tabular_random_walk"
TD_ALPHAS = (0.05, 0.1, 0.15)
MC_ALPHAS = (0.01, 0.02, 0.03, 0.04)
TRUE_V = np.arange(1, 6) / 6


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=1000)
    p.add_argument("--num-episodes", type=int, default=100)
    args = p.parse_args(argv)
    env = TabularEnv(random_walk(), max_steps_in_episode=1000)
    base = TabularConfig(
        algorithm="td0",
        num_episodes=args.num_episodes,
        q_init="constant",
        q_init_value=0.5,
        max_episode_steps=100,
    )
    record = lambda carry: carry.tables.v  # noqa: E731
    rms = {}
    histories = {}
    for alg, alphas in (("td0", TD_ALPHAS), ("mc", MC_ALPHAS)):
        fn = history_fn(env, env.default_params, dataclasses.replace(base, algorithm=alg), record)
        with Timer(f"{alg}: {len(alphas)} alphas x {args.seeds} runs"):
            res = run_sweep(
                fn,
                {"alpha": alphas},
                num_seeds=args.seeds,
                chunk_size=len(alphas) * args.seeds,
            )
        v_hist = res.values[1][..., 1:6]  # [alpha, seed, E + 1, 5]
        histories[alg] = v_hist
        err = np.sqrt(np.mean((v_hist - TRUE_V) ** 2, axis=-1))  # [alpha, seed, E + 1]
        for i, a in enumerate(alphas):
            rms[(alg, a)] = summarize(err[i], axis=0)

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5))
    single = histories["td0"][TD_ALPHAS.index(0.1), 0]  # run 0, [E + 1, 5]
    for j, e in enumerate(k for k in (0, 1, 10, 100) if k <= args.num_episodes):
        ax0.plot(range(5), single[e], "o-", color=COLORS[j], label=f"{e} episodes")
    ax0.plot(range(5), TRUE_V, "k--", label="true values")
    ax0.set_xticks(range(5), list("ABCDE"))
    ax0.set_xlabel("State")
    ax0.set_ylabel("Estimated value")
    ax0.set_title("TD(0), alpha = 0.1 (one run)")
    ax0.legend()
    episodes = np.arange(args.num_episodes + 1)
    for i, a in enumerate(TD_ALPHAS):
        band(ax1, episodes, rms[("td0", a)], f"TD alpha={a}", COLORS[i])
    for i, a in enumerate(MC_ALPHAS):
        band(ax1, episodes, rms[("mc", a)], f"MC alpha={a}", COLORS[3 + i], linestyle="--")
    ax1.set_xlabel("Walks / Episodes")
    ax1.set_ylabel("Empirical RMS error, averaged over states")
    ax1.set_title(f"Example 6.2 ({args.seeds} runs, 95% bootstrap CI)")
    ax1.set_ylim(0, 0.25)
    ax1.legend(ncol=2, fontsize=8)

    summary = {"num_seeds": args.seeds, "num_episodes": args.num_episodes, "rms": {}}
    table = {
        "algorithm": [],
        "alpha": [],
        "episode": [],
        "rms_mean": [],
        "ci_low": [],
        "ci_high": [],
    }
    print(f"RMS error after {args.num_episodes} episodes (mean [95% CI]) and its minimum:")
    for (alg, a), agg in rms.items():
        final = f"{agg.mean[-1]:.4f} [{agg.ci_low[-1]:.4f}, {agg.ci_high[-1]:.4f}]"
        print(f"  {alg:4s} alpha={a:<5} {final}   min {agg.mean.min():.4f} at {agg.mean.argmin()}")
        summary["rms"][f"{alg}_alpha{a}"] = {
            "final": agg.mean[-1],
            "ci": [agg.ci_low[-1], agg.ci_high[-1]],
            "min": agg.mean.min(),
            "argmin": int(agg.mean.argmin()),
        }
        for col, val in zip(
            table, (alg, a, episodes, agg.mean, agg.ci_low, agg.ci_high), strict=True
        ):
            table[col].append(np.broadcast_to(val, episodes.shape))
    table = {k: np.concatenate(v) for k, v in table.items()}
    save_outputs(NAME, args.out, fig, summary, {"rms_curves": table})


if __name__ == "__main__":
    main()
