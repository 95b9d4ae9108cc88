"""Sections ``mjx_ppo_ant``, ``mjx_ppo_humanoid``, ``mjx_sac`` and ``mjx_seeds``: jaxrl's
PPO/SAC vs brax's trainers on MJX with brax's published settings
(:mod:`experiments.mjx.configs`), same device.

* ``mjx_ppo_ant`` / ``mjx_ppo_humanoid``: PPO on Ant (5M env steps) / Humanoid (3M), 3 seeds
  per library, through :func:`experiments.bench.mjx_brax.bench_ppo` (3 equal epochs; steady
  state = last epoch).
* ``mjx_sac``: SAC on Hopper (32,768 env steps after the 8,192-step prefill), 2 seeds.
* ``mjx_seeds``: 8 seeds of Ant PPO as one ``jit(vmap(train))`` program vs 1 seed
  (4 updates = 1.3M env steps per seed), wall-clock of the compiled program.

The budgets are a fraction of brax's published ones (50M steps for Ant/Humanoid PPO), so the
sections run in minutes: throughput, compile time and time to the first epoch do not depend
on the budget; the evaluation returns compare the libraries at that budget only, and the
return target says *inconclusive* below the published budget or the seeds it asks.

A row is one library's run of one seed (seed 0 of jaxrl, seed 0 of brax, seed 1 of jaxrl,
...). The three trainer sections write ``<section>.json`` with ``complete: false`` after
every row, so a section stopped before its end keeps what it finished. The next run of the
section resumes from that file: when it is ``complete: false``, of the same ``--quick``
setting, and every row has this run's algorithm, env and planned env steps
(:func:`experiments.bench.mjx_brax.env_steps`), its rows are kept and only the missing
(seed, library) pairs run; any other file is overwritten from scratch.

Each process runs with JAX's persistent compilation cache in a fresh folder, shared by both
libraries: a library's first row in the process compiles from scratch, its later rows find
the cache warm (jaxrl's own CLI keeps such a cache across launches; brax's trainer does not).
Rows record which as ``compile_cache: "cold" | "warm"``. The summary's "cold" figures are the
first cold row's, the "warm" time to the first epoch the first warm row's (rows without the
field come from one process: the first is cold, the second warm).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import tempfile
import types
from typing import Any

import jax
import numpy as np

import envs
from experiments.bench import mjx_brax as bmp
from experiments.bench import mjx_budget
from experiments.bench.common import (
    SectionArgs,
    calls_so_far,
    compile_timed,
    enable_compile_cache,
    have,
    median_time,
    read_previous,
    resume,
    target,
    write_partial,
)
from experiments.mjx.configs import ppo_settings, sac_settings
from experiments.mjx.train import sized
from jaxrl.agents import ppo

PPO_STEPS = {"ant": 5_000_000, "humanoid": 3_000_000}
SAC_STEPS = {"hopper": 8_192 + 32_768}
SEEDS, SAC_SEEDS, EPOCHS, EVAL_EPISODES = 3, 2, 3, 128
SEEDS_SCALING = (1, 8)
SCALING_UPDATES = 4
_NO_SIZES = dict(num_envs=None, batch_size=None, unroll_length=None, num_minibatches=None,
                 episode_length=None, updates_per_batch=None, hidden=None)  # fmt: skip
QUICK_PPO = dict(num_envs=8, batch_size=8, num_minibatches=2, unroll_length=5,
                 episode_length=20, updates_per_batch=None, hidden=[16])  # fmt: skip
QUICK_SAC = dict(num_timesteps=512, num_envs=8, min_replay_size=64, batch_size=16,
                 grad_updates_per_step=2, hidden_sizes=(16,), episode_length=20)  # fmt: skip
QUICK = dict(steps=160, env="hopper", seeds=2, eval_episodes=2)


def _ppo_settings(name: str, steps: int, quick: bool):
    return sized(ppo_settings(name), types.SimpleNamespace(**(QUICK_PPO if quick else _NO_SIZES)),
                 steps)  # fmt: skip


def _cache_states(rows: list[dict]) -> list[str | None]:
    """``compile_cache`` of each row of one (algo, env, impl); a row without the field (one
    process ran them all): "cold" first, "warm" second, None after."""
    by_position = ("cold", "warm")
    return [r.get("compile_cache", by_position[i] if i < 2 else None) for i, r in enumerate(rows)]


def _summary(rows: list[dict]) -> dict:
    """Per (algo, env, impl): the first cold-cache row's timings, the first warm-cache row's
    time to the first epoch, the median steady speed and the returns of all its rows."""
    out = {}
    for key in sorted({(r["algo"], r["env"], r["impl"]) for r in rows}):
        rs = [r for r in rows if (r["algo"], r["env"], r["impl"]) == key]
        states = _cache_states(rs)
        cold = rs[states.index("cold")]
        warm = rs[states.index("warm")] if "warm" in states else None
        out["/".join(key)] = {
            "seeds": len(rs),
            "steady_env_steps_per_s": statistics.median(r["steady_env_steps_per_s"] for r in rs),
            "compile_s_cold": cold["compile_s"],
            "time_to_first_epoch_s_cold": cold["time_to_first_epoch_s"],
            "time_to_first_epoch_s_warm": warm["time_to_first_epoch_s"] if warm else None,
            "train_wall_s_cold": cold["train_wall_s"],
            "env_steps": cold["env_steps"],
            "eval_return_mean": float(np.mean([r["eval_return"] for r in rs])),
            "eval_return_per_seed": [r["eval_return"] for r in rs],
        }
    return out


def published_budget(algo: str, env: str) -> int:
    """brax's published env-step budget of ``algo`` on ``env`` (:mod:`experiments.mjx.configs`):
    what the return target asks (a return at a smaller budget does not settle it)."""
    return (ppo_settings if algo == "ppo" else sac_settings)(env).num_timesteps


def _targets(summary: dict, algo: str, env: str) -> dict:
    """The targets of one (algo, env) from :func:`_summary`. The return target asks for
    :data:`SEEDS` (SAC: :data:`SAC_SEEDS`) seeds of each library at brax's published budget
    and is *inconclusive* on less; the warm-cache first epoch compares both libraries' first
    warm-cache rows (pending until both have one)."""
    ours, theirs = summary.get(f"{algo}/{env}/jaxrl"), summary.get(f"{algo}/{env}/brax")
    if ours is None or theirs is None:
        return {}
    speed = ours["steady_env_steps_per_s"] / theirs["steady_env_steps_per_s"]
    ret, peer_ret = ours["eval_return_mean"], theirs["eval_return_mean"]
    first = ours["time_to_first_epoch_s_cold"] / theirs["time_to_first_epoch_s_cold"]
    warm, peer_warm = ours["time_to_first_epoch_s_warm"], theirs["time_to_first_epoch_s_warm"]
    first_warm = warm / peer_warm if warm and peer_warm else None
    name = f"{algo.upper()} {env}"
    seeds = min(ours["seeds"], theirs["seeds"])
    evidence = dict(seeds=seeds, seeds_asked=SEEDS if algo == "ppo" else SAC_SEEDS,
                    budget=min(ours["env_steps"], theirs["env_steps"]),
                    budget_asked=published_budget(algo, env))  # fmt: skip
    out = {
        f"{algo}_{env}_return": target(
            f"{name}: greedy eval return vs brax, {seeds} seeds, {ours['env_steps']:,} steps",
            ">= brax", ret, ret >= peer_ret, peer=peer_ret, **evidence),
        f"{algo}_{env}_first_epoch": target(
            f"{name}: time to the first finished epoch vs brax (both cold)", "<= 0.5x",
            first, first <= 0.5),
        f"{algo}_{env}_first_epoch_cached": target(
            f"{name}: time to the first epoch vs brax, both with a warm compile cache",
            "<= 0.5x", first_warm, None if first_warm is None else first_warm <= 0.5),
    }  # fmt: skip
    if algo == "ppo":
        out[f"ppo_{env}_speed"] = target(
            f"PPO {env}: steady-state env steps/s vs brax", ">= 1.2x", speed, speed >= 1.2
        )
    else:
        out[f"sac_{env}_speed"] = target(
            f"SAC {env}: steady-state env steps/s vs brax (no target set)", "report", speed, None
        )
    return out


def _resume(
    previous: Any,
    quick: bool,
    algo: str,
    env: str,
    steps: dict[str, int],
    pairs: list[tuple[int, str]],
) -> tuple[list[dict], list[tuple[int, str]]]:
    """``(rows kept, (seed, impl) pairs left to run)`` of a run that wants ``pairs``.

    ``previous`` is the section's earlier JSON (None: none or unreadable). Its rows are kept
    when it is ``complete: false``, has the same ``quick`` and every row has ``algo``,
    ``env`` and the env steps ``steps[impl]`` of its impl; otherwise the run starts afresh
    (:func:`experiments.bench.common.resume`).
    """

    def matches(r: dict) -> bool:
        size = (r.get("algo"), r.get("env"), r.get("env_steps"))
        return size == (algo, env, steps.get(r.get("impl")))

    return resume(previous, quick, matches, lambda r: (r.get("seed"), r.get("impl")), pairs)


def _trainers(args: SectionArgs, section: str, algo: str, env: str) -> dict:
    """``seeds`` runs of each library on ``env`` (``--quick``: Hopper, tiny sizes), resuming
    an unfinished earlier run of the section (see the module docstring)."""
    bmp.patch_jax_for_brax()
    with_brax = have("brax")
    impls = bmp.IMPLS if with_brax else ("jaxrl",)
    name = QUICK["env"] if args.quick else env
    seeds = QUICK["seeds"] if args.quick else SEEDS if algo == "ppo" else SAC_SEEDS
    episodes = QUICK["eval_episodes"] if args.quick else EVAL_EPISODES
    if algo == "ppo":
        settings = _ppo_settings(name, QUICK["steps"] if args.quick else PPO_STEPS[env], args.quick)
        bench = bmp.bench_ppo
    else:
        changes = QUICK_SAC if args.quick else {"num_timesteps": SAC_STEPS[env]}
        settings = dataclasses.replace(sac_settings(name), **changes)
        bench = bmp.bench_sac
    path = args.out / f"{section}.json"
    pairs = [(seed, impl) for seed in range(seeds) for impl in impls]
    steps = bmp.env_steps(settings, EPOCHS)
    previous = read_previous(path)
    rows, todo = _resume(previous, args.quick, algo, name, steps, pairs)
    calls = calls_so_far(previous, bool(rows))
    print(f"[{section}] kept {len(rows)} rows of {path}; to run (seed, impl): {todo}", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        enable_compile_cache(cache)
        ran: set[str] = set()
        for seed, impl in todo:
            (row,) = bench(name, settings, EPOCHS, episodes, seed, (impl,))
            rows.append({**row, "compile_cache": "warm" if impl in ran else "cold"})
            ran.add(impl)
            print(rows[-1], flush=True)
            write_partial(args, section, _result(rows, algo, name, with_brax, calls))
    return {**_result(rows, algo, name, with_brax, calls), "complete": with_brax}


def _result(rows: list[dict], algo: str, env: str, with_brax: bool, calls: int) -> dict:
    summary = _summary(rows)
    result = {"rows": rows, "summary": summary, "targets": _targets(summary, algo, env),
              "matmul_precision": "highest", "calls": calls}  # fmt: skip
    if not with_brax:
        result["note"] = "skipped: no brax (jaxrl only)"
    return result


def run_ppo_ant(args: SectionArgs) -> dict:
    """Ant at brax's full budget: :func:`experiments.bench.mjx_budget.run_section`."""
    return mjx_budget.run_section(args, "mjx_ppo_ant", "ant")


def run_ppo_humanoid(args: SectionArgs) -> dict:
    """Humanoid at brax's full budget: :func:`experiments.bench.mjx_budget.run_section`."""
    return mjx_budget.run_section(args, "mjx_ppo_humanoid", "humanoid")


def run_sac(args: SectionArgs) -> dict:
    return _trainers(args, "mjx_sac", "sac", "hopper")


def run_seeds(args: SectionArgs) -> dict:
    """8 seeds of Ant PPO in one program vs 1 seed: wall-clock of the compiled programs."""
    name = "hopper" if args.quick else "ant"
    base = _ppo_settings(name, 10**9, args.quick)
    updates = 2 if args.quick else SCALING_UPDATES
    settings = dataclasses.replace(base, num_timesteps=updates * base.steps_per_update)
    config = settings.ppo_config()
    env, params = envs.make(name, max_steps=settings.episode_length)
    trainer = ppo.make_train(config, env, params)

    def final_return(key):
        _, metrics = trainer(key)
        return metrics["episode_return"][-1]

    rows = []
    for n in SEEDS_SCALING:
        keys = jax.random.split(jax.random.key(0), n)
        compiled, compile_s = compile_timed(jax.vmap(final_return), keys)
        run_s, _ = median_time(lambda c=compiled, k=keys: c(k), 1)
        rows.append({"seeds": n, "compile_s": compile_s, "run_s": run_s,
                     "env_steps_per_seed": config.num_updates * config.batch_size,
                     "env_steps_per_s": n * config.num_updates * config.batch_size / run_s})  # fmt: skip
        print(rows[-1], flush=True)
    ratio = rows[1]["run_s"] / rows[0]["run_s"]
    return {
        "env": name,
        "num_envs_per_seed": config.num_envs,
        "rows": rows,
        "targets": {
            "ppo_ant_8_seeds": target(
                f"8 seeds of {name} PPO in one program vs 1 seed, wall-clock",
                "<= 3x",
                ratio,
                ratio <= 3.0,
            ),
        },  # fmt: skip
        "note_budget": f"{updates} updates x {config.batch_size:,} steps per seed "
        f"({math.prod((updates, config.batch_size)):,})",
    }


__all__ = ["published_budget", "run_ppo_ant", "run_ppo_humanoid", "run_sac", "run_seeds"]
