"""Throughput of jaxrl.tabular Q-learning vs the number of parallel seeds, and a NumPy loop.

Q-learning (epsilon-greedy 0.1, alpha 0.1, Q = 0) on a 10x10 gridworld (start top-left, goal
bottom-right terminal, -1 per step, time limit 200) through the generic ``TabularEnv``, as
``jax.jit(jax.vmap(make_train(...)))(keys)`` for 1, 4, 16, ... (``--log2-step``) up to
``2**max_log2_seeds`` seeds:

* ``steps``: the step mode (``num_steps`` set: a continuing stream with auto-reset, a
  fixed-length ``lax.scan`` of ``steps_per_update`` steps per update);
* ``episodes``: the episode mode (one ``lax.while_loop`` per episode; under ``vmap`` each
  episode lasts as long as the longest one in the batch, so only the steps seeds really took
  are counted).

Visit counts are off (``count_visits=False``: plain Q-learning does not need them; one
scatter per step less) unless ``--count-visits``. Side by side, in the same run: a plain
Python/NumPy Q-learning loop on the same MDP (how tabular RL is usually written). Compile
time is measured separately (``lower().compile()``); the steady-state time is the median of
``--repeats`` calls after one warm-up call. Writes
``results/bench_tabular/bench_tabular.json`` and ``.png``.

    python -m experiments.bench_tabular                      # CPU smoke size (2^8 seeds)
    python -m experiments.bench_tabular --max-log2-seeds 17  # GPU (the default there)
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from envs.tabular import TabularEnv, gridworld  # noqa: E402
from jaxrl.tabular import TabularConfig, make_train  # noqa: E402

NAME = "bench_tabular"
SIZE = 10
TIME_LIMIT = 200
ALPHA, EPSILON = 0.1, 0.1


def make_env() -> TabularEnv:
    layout = ["S" + "." * (SIZE - 1)] + ["." * SIZE] * (SIZE - 2) + ["." * (SIZE - 1) + "G"]
    return TabularEnv(gridworld(layout, terminal="G", step_reward=-1.0), TIME_LIMIT)


def numpy_q_learning(env: TabularEnv, num_steps: int, seed: int = 0) -> tuple[float, float]:
    """Q-learning as a Python loop over NumPy arrays; returns ``(steps/s, mean return)``."""
    m = env.model
    next_states, probs = np.asarray(m.next_states), np.asarray(m.probs)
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
        target = r if done else r + gamma * q[s2].max()
        q[s, a] += ALPHA * (target - q[s, a])
        t += 1
        ret += r
        if done or t >= TIME_LIMIT:
            returns.append(ret)
            s, t, ret = start, 0, 0.0
        else:
            s = s2
    elapsed = time.perf_counter() - t0
    return num_steps / elapsed, float(np.mean(returns[-20:])) if returns else float("nan")


def time_jax(env, cfg: TabularConfig, num_seeds: int, repeats: int, hlo_stats=False) -> dict:
    trainer = make_train(cfg, env, env.default_params)
    keys = jax.random.split(jax.random.key(0), num_seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(trainer)).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    if hlo_stats:
        text = compiled.as_text()
        counts = {op: text.count(f" {op}(") for op in ("fusion", "while", "scatter", "custom-call")}
        print(f"  compiled HLO op counts: {counts}", flush=True)
    out = jax.block_until_ready(compiled(keys))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(keys))
        times.append(time.perf_counter() - t0)
    run_s = float(np.median(times))
    env_steps = float(np.sum(np.asarray(out.env_steps[:, -1], np.float64)))
    last = np.asarray(out.episode_returns[:, -1], np.float64)
    return {
        "num_seeds": num_seeds,
        "compile_s": compile_s,
        "run_s": run_s,
        "env_steps": env_steps,
        "steps_per_s": env_steps / run_s,
        "final_return_mean": float(np.nanmean(last)),
    }


def main() -> None:
    on_cpu = jax.default_backend() == "cpu"
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--max-log2-seeds", type=int, default=8 if on_cpu else 17)
    p.add_argument("--log2-step", type=int, default=2,
                   help="seed counts 2^0, 2^step, 2^(2 step), ... and 2^max")  # fmt: skip
    p.add_argument("--steps", type=int, default=2000, help="env steps per seed (step mode)")
    p.add_argument("--steps-per-update", type=int, default=500)
    p.add_argument("--scan-unroll", type=int, default=4)
    p.add_argument("--episodes", type=int, default=10, help="episodes per seed (episode mode)")
    p.add_argument("--max-log2-seeds-episodes", type=int, default=None,
                   help="largest batch for the episode mode (default: same)")  # fmt: skip
    p.add_argument("--seeds", default=None, help="comma-separated seed counts (overrides log2)")
    p.add_argument("--modes", default="steps,episodes")
    p.add_argument("--hlo-stats", action="store_true", help="print kernel counts of the program")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--count-visits", action="store_true", help="also keep [S, A] visit counts")
    p.add_argument("--numpy-steps", type=int, default=200_000)
    p.add_argument("--out", type=Path, default=Path("results") / NAME)
    args = p.parse_args()
    modes = args.modes.split(",")
    env = make_env()
    device = jax.devices()[0]
    print(f"device: {device.device_kind} ({jax.default_backend()}), jax {jax.__version__}")

    np_sps, np_ret = numpy_q_learning(env, args.numpy_steps)
    print(f"NumPy loop: {np_sps:.3g} steps/s (mean return of the last 20 episodes {np_ret:.1f})")

    cfgs = {
        "steps": TabularConfig(
            alpha=ALPHA, epsilon=EPSILON, num_steps=args.steps,
            steps_per_update=args.steps_per_update, scan_unroll=args.scan_unroll,
            max_episode_steps=TIME_LIMIT, count_visits=args.count_visits,
        ),
        "episodes": TabularConfig(
            alpha=ALPHA, epsilon=EPSILON, num_episodes=args.episodes, max_episode_steps=TIME_LIMIT,
            count_visits=args.count_visits,
        ),
    }  # fmt: skip
    rows = {m: [] for m in modes}
    print(f"{'mode':9s} {'seeds':>7s} {'compile s':>9s} {'run s':>8s} {'steps/s':>10s} "
          f"{'x NumPy':>8s} {'return':>7s}")  # fmt: skip
    for mode in modes:
        top = args.max_log2_seeds
        if mode == "episodes" and args.max_log2_seeds_episodes is not None:
            top = args.max_log2_seeds_episodes
        sizes = sorted({2**k for k in range(0, top + 1, args.log2_step)} | {2**top})
        if args.seeds:
            sizes = [int(x) for x in args.seeds.split(",")]
        for num_seeds in sizes:
            r = time_jax(env, cfgs[mode], num_seeds, args.repeats, args.hlo_stats)
            r["speedup_vs_numpy"] = r["steps_per_s"] / np_sps
            rows[mode].append(r)
            print(f"{mode:9s} {r['num_seeds']:7d} {r['compile_s']:9.2f} {r['run_s']:8.4f} "
                  f"{r['steps_per_s']:10.3g} {r['speedup_vs_numpy']:8.1f} "
                  f"{r['final_return_mean']:7.1f}", flush=True)  # fmt: skip

    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "device": device.device_kind,
        "backend": jax.default_backend(),
        "jax_version": jax.__version__,
        "host": platform.node(),
        "env": f"{SIZE}x{SIZE} gridworld, TabularEnv (time limit {TIME_LIMIT})",
        "algorithm": f"q_learning, epsilon {EPSILON}, alpha {ALPHA}",
        "args": {k: str(v) for k, v in vars(args).items()},
        "numpy_steps_per_s": np_sps,
        "jax": rows,
    }
    (args.out / f"{NAME}.json").write_text(json.dumps(result, indent=2))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for mode, label in (("steps", "jaxrl step mode"), ("episodes", "jaxrl episode mode")):
        if rows.get(mode):
            ax.plot([r["num_seeds"] for r in rows[mode]], [r["steps_per_s"] for r in rows[mode]],
                    "o-", label=label)  # fmt: skip
    ax.axhline(np_sps, color="k", ls="--", label=f"NumPy loop ({np_sps:.2g} steps/s)")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("parallel seeds")
    ax.set_ylabel("environment steps / s")
    ax.set_title(f"Tabular Q-learning, {SIZE}x{SIZE} gridworld ({device.device_kind})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(args.out / f"{NAME}.png", dpi=120, bbox_inches="tight")
    best = max(rows.get("steps") or rows[modes[0]], key=lambda r: r["steps_per_s"])
    print(f"best: {best['steps_per_s']:.3g} steps/s at {best['num_seeds']} seeds "
          f"= {best['speedup_vs_numpy']:.0f}x the NumPy loop; saved {args.out}")  # fmt: skip


if __name__ == "__main__":
    main()
