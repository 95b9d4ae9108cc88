"""Sutton & Barto (2018) Example 6.5: SARSA on the windy gridworld.

epsilon-greedy SARSA (epsilon 0.1, alpha 0.5, Q = 0) for 170 episodes. Left: episodes
completed against time steps (mean over runs, 95% bootstrap band), as in the book's figure.
Right: the greedy path of one run after training. Printed: time steps taken by the 170
episodes, the late episodes' epsilon-greedy length (the book: about 17), and the greedy path
length (optimal: 15). With alpha 0.5 the estimates stay noisy, and after 170 episodes the
greedy policy of many runs prefers an action that the wind turns into a self-loop (its value
is only about 1 below the best one), so the greedy path is reported as a distribution.

    python -m experiments.tabular.windy [--seeds 1000]
"""

from __future__ import annotations

import jax
import matplotlib.pyplot as plt
import numpy as np

from envs.tabular import TabularEnv, problem_grid_info, windy_gridworld
from experiments import cli
from experiments.tabular.common import COLORS, Timer, band, on_grid, save_outputs, summarize
from jaxrl.tabular import TabularConfig, greedy_rollout, make_train
from jaxrl.workflow.sweep import config_fn, run_sweep

NAME = "tabular_windy"
WIND = (0, 0, 0, 1, 1, 1, 2, 2, 1, 0)


def draw_path(ax, info, states, title: str) -> None:
    rows, cols = info.shape
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    ax.set_xticks(range(cols), [str(w) for w in WIND] if cols == len(WIND) else None)
    ax.set_yticks([])
    ax.set_xticks(np.arange(-0.5, cols), minor=True)
    ax.set_yticks(np.arange(-0.5, rows), minor=True)
    ax.grid(which="minor", color="0.8")
    ax.tick_params(which="minor", length=0)
    rc = info.cells[np.asarray(states)]
    ax.plot(rc[:, 1], rc[:, 0], "-o", color="tab:red", markersize=4)
    for ch in "SG":
        (s,) = info.cells_with(ch)
        r, c = info.cells[s]
        ax.text(c, r, ch, ha="center", va="center", fontsize=14, weight="bold")
    ax.set_xlabel("wind strength per column")
    ax.set_title(title)


def main(argv: list[str] | None = None) -> None:
    p = cli.parser(__doc__, __spec__.name, seeds=1000)
    p.add_argument("--num-episodes", type=int, default=170)
    args = p.parse_args(argv)
    mdp = windy_gridworld()
    env = TabularEnv(mdp, max_steps_in_episode=100_000)
    info = problem_grid_info("windy_gridworld")
    cfg = TabularConfig(
        algorithm="sarsa",
        alpha=0.5,
        epsilon=0.1,
        num_episodes=args.num_episodes,
        max_episode_steps=100_000,
    )
    fn = config_fn(lambda c: make_train(c, env, env.default_params), cfg)
    with Timer(f"SARSA, {args.seeds} runs x {args.num_episodes} episodes"):
        res = run_sweep(fn, None, num_seeds=args.seeds, chunk_size=args.seeds)
    out = res.values
    steps = np.asarray(out.env_steps)  # [seed, E] cumulative
    lengths = np.asarray(out.episode_lengths)
    rollout = jax.jit(jax.vmap(greedy_rollout, (None, None, 0, None, None)), static_argnums=(0, 4))
    roll = rollout(env, env.default_params, out.q, jax.random.key(0), 200)
    greedy_len = np.where(np.asarray(roll.terminated), np.asarray(roll.length), np.inf)

    t_grid = np.linspace(0, steps[:, -1].min(), 400)  # every run still training
    episodes = on_grid(steps, np.arange(1, args.num_episodes + 1), t_grid, before=0.0)
    agg = summarize(episodes, axis=0)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5))
    band(ax0, t_grid, agg, f"SARSA (mean of {args.seeds} runs)", COLORS[0])
    ax0.plot(steps[0], np.arange(1, args.num_episodes + 1), color="0.5", lw=0.8, label="run 0")
    ax0.set_xlabel("Time steps")
    ax0.set_ylabel("Episodes")
    ax0.set_title("Example 6.5: windy gridworld, SARSA (eps 0.1, alpha 0.5)")
    ax0.legend()
    shown = int(np.argmin(greedy_len))  # the first run with the shortest greedy path
    draw_path(
        ax1,
        info,
        roll.states[shown][: int(roll.length[shown]) + 1],
        f"greedy path of run {shown} after {args.num_episodes} episodes: "
        f"{int(roll.length[shown])} steps",
    )

    total = summarize(steps[:, -1], axis=0)
    late = summarize(lengths[:, -20:].mean(1), axis=0)
    optimal = float(np.mean(greedy_len == 15))
    finite = np.isfinite(greedy_len)
    summary = {
        "num_seeds": args.seeds,
        "num_episodes": args.num_episodes,
        "time_steps_total": {"mean": total.mean, "ci": [total.ci_low, total.ci_high]},
        "last20_episode_length": {"mean": late.mean, "ci": [late.ci_low, late.ci_high]},
        "greedy_path_length_mean": float(greedy_len[finite].mean()),
        "greedy_reaches_goal_fraction": float(finite.mean()),
        "greedy_optimal_fraction": optimal,
    }
    print(
        f"time steps for {args.num_episodes} episodes: {total.mean:.0f} "
        f"[{total.ci_low:.0f}, {total.ci_high:.0f}] (book: about 8000)\n"
        f"epsilon-greedy length of the last 20 episodes: {late.mean:.2f} "
        f"[{late.ci_low:.2f}, {late.ci_high:.2f}] (book: about 17)\n"
        f"greedy path: reaches the goal in {100 * finite.mean():.1f}% of runs, mean length "
        f"{greedy_len[finite].mean():.2f}, optimal (15 steps) in {100 * optimal:.1f}%"
    )
    curve = {
        "time_step": t_grid,
        "episodes_mean": agg.mean,
        "ci_low": agg.ci_low,
        "ci_high": agg.ci_high,
    }
    save_outputs(NAME, args.out, fig, summary, {"episodes_vs_steps": curve})


if __name__ == "__main__":
    main()
