"""Section ``mjx_env``: raw MJX env steps/s, jaxrl's envs vs brax's (``backend="mjx"``), same
device; plain and with the training wrappers.

    python -m experiments.bench.mjx_env --out DIR [--quick]

For each env (:data:`FULL`: Ant and Humanoid, 4,096 envs), both implementations step the
batch with zero actions through ``jax.jit(jax.vmap(step))``, one env step per call. Compile
time (``lower().compile()``) of ``reset`` and ``step`` is reported apart from the steady
state (median over ``repeats`` timings of ``calls`` back-to-back calls, after one warm-up
call). The wrapped variant times jaxrl's ``VecEnv(EpisodeStatistics(AutoReset))`` (what
PPO/SAC use) against brax's ``wrappers.training.wrap`` (episode limit + auto-reset).
``--quick``: Hopper, 2 envs, raw only (the wrapped envs are compiled by the mjx_ppo/mjx_sac
quick runs). Without brax only jaxrl's envs are timed (recorded in ``note``). Writes
``DIR/mjx_env.json`` and ``DIR/mjx_env.png``.
"""

from __future__ import annotations

import statistics
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

import envs
from envs.wrappers import AutoReset, EpisodeStatistics, VecEnv
from experiments.bench.common import SectionArgs, have, section_main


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


def _plot(rows: list[dict], path: Path) -> None:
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


FULL = dict(envs=("ant", "humanoid"), num_envs=4096, calls=20, repeats=5, wrapped=True)
QUICK = dict(envs=("hopper",), num_envs=2, calls=1, repeats=1, wrapped=False)


def measure(c: dict, with_brax: bool) -> list[dict]:
    """One row per (env, raw/wrapped, implementation) at the sizes ``c``."""
    device = jax.devices()[0].device_kind
    rows = []
    impls = [("jaxrl", bench_ours)] + ([("brax", bench_brax)] if with_brax else [])
    for name in c["envs"]:
        for wrapped in (False, True) if c["wrapped"] else (False,):
            for impl, bench in impls:
                r = bench(name, c["num_envs"], c["calls"], c["repeats"], wrapped)
                r.update(env=name, impl=impl, wrapped=wrapped, num_envs=c["num_envs"],
                         device=device)  # fmt: skip
                r["env_steps_per_s"] = c["num_envs"] / r["step_s"]
                rows.append(r)
                print(
                    f"{name:10s} {impl:5s} {'wrapped' if wrapped else 'raw':7s} "
                    f"{r['env_steps_per_s']:>14,.0f} steps/s  step {r['step_s'] * 1e3:8.2f} ms  "
                    f"compile reset {r['reset_compile_s']:6.1f}s step {r['step_compile_s']:6.1f}s",
                    flush=True,
                )
    for r in rows:  # ratio to brax's same env/variant
        peer = [p for p in rows
                if p["impl"] == "brax" and (p["env"], p["wrapped"]) == (r["env"], r["wrapped"])]  # fmt: skip
        r["speed_vs_brax"] = r["env_steps_per_s"] / peer[0]["env_steps_per_s"] if peer else None
    return rows


def run(args: SectionArgs) -> dict:
    c = QUICK if args.quick else FULL
    with_brax = have("brax")
    rows = measure(c, with_brax)
    _plot(rows, args.out / "mjx_env.png")
    result = {"rows": rows, "complete": with_brax, "sizes": c}
    if not with_brax:
        result["note"] = "skipped: no brax (jaxrl only)"
    return result


__all__ = ["FULL", "QUICK", "bench_brax", "bench_ours", "measure", "run"]

if __name__ == "__main__":
    section_main("mjx_env", run)
