"""Section ``tabular``: tabular Q-learning env steps/s vs parallel seeds, and vs a NumPy loop.

    python -m experiments.bench.tabular --out DIR [--quick]

Q-learning (epsilon-greedy 0.1, alpha 0.1, Q = 0) on a 10x10 gridworld (start top-left, goal
bottom-right terminal, -1 per step, time limit 200) through the generic ``TabularEnv``, as
``jax.jit(jax.vmap(make_train(...)))(keys)`` at each seed count of :data:`FULL`:

* ``steps``: the step mode (``num_steps`` set: a continuing stream with auto-reset, a
  fixed-length ``lax.scan`` of ``steps_per_update`` steps per update);
* ``episodes`` (``--quick`` only): the episode mode (one ``lax.while_loop`` per episode;
  under ``vmap`` each episode lasts as long as the longest one in the batch, so only the
  steps seeds really took are counted).

Visit counts are off (``count_visits=False``: plain Q-learning does not need them). Side by
side, in the same run: a plain Python/NumPy Q-learning loop on the same MDP (how tabular RL
is usually written). Compile time is measured separately (``lower().compile()``); the
steady-state time is the median of ``repeats`` calls after one warm-up call. Targets (for an
H100): >= 2e9 env steps/s at 2^17 seeds and >= 10,000x the NumPy loop.
Writes ``DIR/tabular.json`` and ``DIR/tabular.png``.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np

from envs.tabular import TabularEnv, gridworld
from experiments.bench.common import SectionArgs, section_main, target
from jaxrl.tabular import TabularConfig, make_train

NAME = "tabular"
SIZE, TIME_LIMIT = 10, 200
ALPHA, EPSILON = 0.1, 0.1
FULL = dict(
    seeds=(1, 64, 1024, 16384, 131072),
    modes=("steps",),
    steps=2000,
    steps_per_update=500,
    scan_unroll=4,
    episodes=10,
    repeats=3,
    numpy_steps=200_000,
)
# one seed count per mode at quick sizes: each (mode, seed count) is a program to compile
QUICK = dict(
    seeds=(2,),
    modes=("steps", "episodes"),
    steps=200,
    steps_per_update=100,
    scan_unroll=4,
    episodes=2,
    repeats=1,
    numpy_steps=2000,
)


def make_env() -> TabularEnv:
    layout = ["S" + "." * (SIZE - 1)] + ["." * SIZE] * (SIZE - 2) + ["." * (SIZE - 1) + "G"]
    return TabularEnv(gridworld(layout, terminal="G", step_reward=-1.0), TIME_LIMIT)


def numpy_q_learning(env: TabularEnv, num_steps: int, seed: int = 0) -> tuple[float, float]:
    """Q-learning as a Python loop over NumPy arrays; returns ``(steps/s, mean return)``."""
    m = env.model
    next_states, probs = np.asarray(m.next_states), np.asarray(m.probs)  # [S, A, K]
    rewards, terminal = np.asarray(m.rewards), np.asarray(m.terminal)
    start = int(np.argmax(np.asarray(m.init)))
    S, A, _ = next_states.shape
    gamma = float(m.gamma)
    rng = np.random.default_rng(seed)
    q = np.zeros((S, A))
    s, t, ret, returns = start, 0, 0.0, []
    t0 = time.perf_counter()
    for _ in range(num_steps):
        if rng.random() < EPSILON:
            a = int(rng.integers(A))
        else:
            row = q[s]
            best = np.flatnonzero(row == row.max())
            a = int(best[rng.integers(len(best))])
        k = int(np.searchsorted(np.cumsum(probs[s, a]), rng.random(), side="right"))
        k = min(k, probs.shape[-1] - 1)
        s2, r = int(next_states[s, a, k]), float(rewards[s, a, k])
        done = bool(terminal[s2])
        td_target = r if done else r + gamma * q[s2].max()
        q[s, a] += ALPHA * (td_target - q[s, a])
        t += 1
        ret += r
        if done or t >= TIME_LIMIT:
            returns.append(ret)
            s, t, ret = start, 0, 0.0
        else:
            s = s2
    elapsed = time.perf_counter() - t0
    return num_steps / elapsed, float(np.mean(returns[-20:])) if returns else float("nan")


def configs(c: dict) -> dict[str, TabularConfig]:
    """The learner of each mode at the sizes ``c`` (:data:`FULL` or :data:`QUICK`)."""
    return {
        "steps": TabularConfig(
            alpha=ALPHA,
            epsilon=EPSILON,
            num_steps=c["steps"],
            steps_per_update=c["steps_per_update"],
            scan_unroll=c["scan_unroll"],
            max_episode_steps=TIME_LIMIT,
            count_visits=False,
        ),
        "episodes": TabularConfig(
            alpha=ALPHA,
            epsilon=EPSILON,
            num_episodes=c["episodes"],
            max_episode_steps=TIME_LIMIT,
            count_visits=False,
        ),
    }


def time_jax(env: TabularEnv, cfg: TabularConfig, num_seeds: int, repeats: int) -> dict:
    """Compile ``jit(vmap(trainer))`` over ``num_seeds`` keys, then time its steady state."""
    trainer = make_train(cfg, env, env.default_params)
    keys = jax.random.split(jax.random.key(0), num_seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(trainer)).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(keys))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(keys))
        times.append(time.perf_counter() - t0)
    run_s = float(np.median(times))
    env_steps = float(np.sum(np.asarray(out.env_steps[:, -1], np.float64)))  # [seeds]
    last = np.asarray(out.episode_returns[:, -1], np.float64)
    return {
        "num_seeds": num_seeds,
        "compile_s": compile_s,
        "run_s": run_s,
        "env_steps": env_steps,
        "steps_per_s": env_steps / run_s,
        "final_return_mean": float(np.nanmean(last)),
    }


def measure(c: dict) -> dict:
    """Every (mode, seed count) of ``c`` and the NumPy loop; the rows of each mode under
    ``"modes"`` (the device and JAX version are the section's, :func:`common.meta`)."""
    env = make_env()
    np_sps, np_ret = numpy_q_learning(env, c["numpy_steps"])
    print(f"NumPy loop: {np_sps:.3g} steps/s (mean return of the last 20 episodes {np_ret:.1f})")
    cfgs = configs(c)
    rows: dict[str, list[dict]] = {m: [] for m in c["modes"]}
    for mode in c["modes"]:
        for num_seeds in c["seeds"]:
            r = time_jax(env, cfgs[mode], num_seeds, c["repeats"])
            r["speedup_vs_numpy"] = r["steps_per_s"] / np_sps
            rows[mode].append(r)
            print(
                f"{mode:9s} {num_seeds:7d} seeds: compile {r['compile_s']:.2f} s, run "
                f"{r['run_s']:.4f} s, {r['steps_per_s']:.3g} steps/s "
                f"({r['speedup_vs_numpy']:.1f}x NumPy)",
                flush=True,
            )
    return {
        "env": f"{SIZE}x{SIZE} gridworld, TabularEnv (time limit {TIME_LIMIT})",
        "algorithm": f"q_learning, epsilon {EPSILON}, alpha {ALPHA}",
        "args": {k: str(v) for k, v in c.items()},
        "numpy_steps_per_s": np_sps,
        "modes": rows,
    }


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, np_sps = result["modes"], result["numpy_steps_per_s"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for mode, label in (("steps", "jaxrl step mode"), ("episodes", "jaxrl episode mode")):
        if rows.get(mode):
            ax.plot(
                [r["num_seeds"] for r in rows[mode]],
                [r["steps_per_s"] for r in rows[mode]],
                "o-",
                label=label,
            )
    ax.axhline(np_sps, color="k", ls="--", label=f"NumPy loop ({np_sps:.2g} steps/s)")
    device = jax.devices()[0].device_kind
    ax.set(
        yscale="log",
        xlabel="parallel seeds",
        ylabel="environment steps / s",
        title=f"Tabular Q-learning, {SIZE}x{SIZE} gridworld ({device})",
    )
    ax.set_xscale("log", base=2)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def run(args: SectionArgs) -> dict:
    result = measure(QUICK if args.quick else FULL)
    plot(result, args.out / f"{NAME}.png")
    best = max(result["modes"]["steps"], key=lambda r: r["num_seeds"])
    result["targets"] = {
        "tabular_steps_per_s": target(
            f"tabular Q-learning env steps/s at {best['num_seeds']:,} seeds",
            ">= 2e9",
            best["steps_per_s"],
            best["steps_per_s"] >= 2e9,
        ),
        "tabular_vs_numpy": target(
            "tabular Q-learning vs the NumPy loop",
            ">= 10,000x",
            best["speedup_vs_numpy"],
            best["speedup_vs_numpy"] >= 1e4,
        ),
    }
    return result


__all__ = ["FULL", "QUICK", "make_env", "measure", "numpy_q_learning", "run", "time_jax"]

if __name__ == "__main__":
    section_main(NAME, run)
