"""Raw MJX env throughput: jaxrl's envs vs brax's ``backend="mjx"`` envs, same device.

For each env, both implementations step ``--num-envs`` envs with zero actions through
``jax.jit(jax.vmap(step))``, one env step per call. Compile time (``lower().compile()``)
of ``reset`` and ``step`` is reported apart from the steady state (median over
``--repeats`` timings of ``--calls`` back-to-back calls, after one warm-up call).
``--wrapped`` adds the training wrappers: jaxrl's ``VecEnv(EpisodeStatistics(AutoReset))``
(what PPO/SAC use) vs brax's ``wrappers.training.wrap`` (episode limit + auto-reset).

Writes ``results/bench_mjx_env/bench_mjx_env.json`` and ``.png`` and prints a table.

    python -m experiments.bench_mjx_env                                   # GPU: 4096 envs
    python -m experiments.bench_mjx_env --num-envs 4 --calls 2 --repeats 2 --envs hopper  # CPU
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import warnings
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

import envs
from envs.wrappers import AutoReset, EpisodeStatistics, VecEnv


def _time_calls(fn: Callable[[Any], Any], state: Any, calls: int, repeats: int) -> float:
    """Median seconds per call of ``state = fn(state)`` (after one warm-up call)."""
    state = jax.block_until_ready(fn(state))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            state = fn(state)
        jax.block_until_ready(state)
        times.append((time.perf_counter() - t0) / calls)
    return statistics.median(times)


def _compile(fn: Callable, *args: Any) -> tuple[Callable, float]:
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - t0


def bench_ours(name: str, num_envs: int, calls: int, repeats: int, wrapped: bool) -> dict:
    env, params = envs.make(name)
    key = jax.random.key(0)
    action = jnp.zeros((num_envs,) + env.action_space(params).shape)
    if wrapped:
        vec = VecEnv(EpisodeStatistics(AutoReset(env)), num_envs)
        reset_fn, step_fn = vec.reset, vec.step
        reset_args = (key, params)
    else:
        reset_fn = jax.vmap(env.reset, in_axes=(0, None))
        step_fn = jax.vmap(env.step, in_axes=(None, 0, 0, None))
        reset_args = (jax.random.split(key, num_envs), params)
    reset, reset_s = _compile(reset_fn, *reset_args)
    _, state = reset(*reset_args)
    step, step_s = _compile(lambda s: step_fn(key, s, action, params)[1], state)
    return {
        "reset_compile_s": reset_s,
        "step_compile_s": step_s,
        "step_s": _time_calls(step, state, calls, repeats),
    }


def bench_brax(name: str, num_envs: int, calls: int, repeats: int, wrapped: bool) -> dict:
    from brax import envs as brax_envs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        benv = brax_envs.get_environment(name, backend="mjx")
    # brax's wrappers need raw uint32 keys (they read the batch shape as key.shape[:-1]).
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    action = jnp.zeros((num_envs, benv.action_size))
    if wrapped:
        from brax.envs.wrappers import training as brax_training

        benv = brax_training.wrap(benv, episode_length=1000)
        reset_fn, step_fn = benv.reset, benv.step
    else:
        reset_fn, step_fn = jax.vmap(benv.reset), jax.vmap(benv.step)
    reset, reset_s = _compile(reset_fn, keys)
    state = reset(keys)
    step, step_s = _compile(lambda s: step_fn(s, action), state)
    return {
        "reset_compile_s": reset_s,
        "step_compile_s": step_s,
        "step_s": _time_calls(step, state, calls, repeats),
    }


def _plot(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r['env']}\n{r['impl']}{' (wrapped)' if r['wrapped'] else ''}" for r in rows]
    fig, ax = plt.subplots(figsize=(max(5, 1.3 * len(rows)), 4))
    colors = ["tab:blue" if r["impl"] == "jaxrl" else "tab:gray" for r in rows]
    ax.bar(range(len(rows)), [r["env_steps_per_s"] for r in rows], color=colors)
    ax.set_xticks(range(len(rows)), labels, fontsize=7)
    ax.set_ylabel("env steps / s")
    ax.set_title(f"MJX env throughput, {rows[0]['num_envs']} envs, {rows[0]['device']}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["ant", "humanoid"])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--calls", type=int, default=20, help="timed calls per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--wrapped", action="store_true", help="also time the training wrappers")
    parser.add_argument("--no-brax", action="store_true", help="only time jaxrl's envs")
    parser.add_argument("--out", default=os.path.join("results", "bench_mjx_env"))
    args = parser.parse_args(argv)

    device = jax.devices()[0].device_kind
    rows = []
    impls = [("jaxrl", bench_ours)] + ([] if args.no_brax else [("brax", bench_brax)])
    for name in args.envs:
        for wrapped in (False, True) if args.wrapped else (False,):
            for impl, bench in impls:
                r = bench(name, args.num_envs, args.calls, args.repeats, wrapped)
                r.update(
                    env=name, impl=impl, wrapped=wrapped, num_envs=args.num_envs, device=device
                )
                r["env_steps_per_s"] = args.num_envs / r["step_s"]
                rows.append(r)
                print(
                    f"{name:10s} {impl:5s} {'wrapped' if wrapped else 'raw':7s} "
                    f"{r['env_steps_per_s']:>14,.0f} steps/s  step {r['step_s'] * 1e3:8.2f} ms  "
                    f"compile reset {r['reset_compile_s']:6.1f}s step {r['step_compile_s']:6.1f}s",
                    flush=True,
                )
    for r in rows:  # ratio to brax's same env/variant
        peer = [
            p
            for p in rows
            if p["impl"] == "brax" and (p["env"], p["wrapped"]) == (r["env"], r["wrapped"])
        ]
        r["speed_vs_brax"] = r["env_steps_per_s"] / peer[0]["env_steps_per_s"] if peer else None
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_mjx_env.json"), "w") as f:
        json.dump({"device": device, "jax": jax.__version__, "rows": rows}, f, indent=2)
    _plot(rows, os.path.join(args.out, "bench_mjx_env.png"))
    print("\n| env | impl | variant | env steps/s | vs brax | compile reset / step (s) |")
    print("|---|---|---|---:|---:|---:|")
    for r in rows:
        ratio = f"{r['speed_vs_brax']:.2f}x" if r["speed_vs_brax"] else "-"
        print(
            f"| {r['env']} | {r['impl']} | {'wrapped' if r['wrapped'] else 'raw'} | "
            f"{r['env_steps_per_s']:,.0f} | {ratio} | "
            f"{r['reset_compile_s']:.1f} / {r['step_compile_s']:.1f} |"
        )
    return rows


if __name__ == "__main__":
    main()
