"""Sections ``mjx_ppo_ant``, ``mjx_ppo_humanoid``, ``mjx_sac``, ``mjx_sac_walker2d`` and
``mjx_seeds``: jaxrl against brax's trainers on MJX, same device.

* ``mjx_ppo_ant`` / ``mjx_ppo_humanoid``: PPO at brax's published budget (50M env steps),
  5 jaxrl seeds in one program against 5 brax runs (:mod:`experiments.bench.mjx_budget`).
* ``mjx_sac`` / ``mjx_sac_walker2d``: SAC on Hopper / Walker2d at brax's published settings
  and budget, the same way (brax's SAC networks are jaxrl's sizes: no matched runs).
* ``mjx_seeds``: 8 seeds of Ant PPO as one ``jit(vmap(train))`` program vs 1 seed
  (4 updates = 1.3M env steps per seed), wall-clock of the compiled program.
"""

from __future__ import annotations

import dataclasses
import math
import types

import jax

import envs
from experiments.bench import mjx_budget
from experiments.bench.common import SectionArgs, compile_timed, median_time, target
from experiments.mjx.configs import ppo_settings
from experiments.mjx.train import sized
from jaxrl.agents import ppo

SEEDS_SCALING = (1, 8)
SCALING_UPDATES = 4


def run_ppo_ant(args: SectionArgs) -> dict:
    """Ant at brax's full budget: :func:`experiments.bench.mjx_budget.run_section`."""
    return mjx_budget.run_section(args, "mjx_ppo_ant", "ant")


def run_ppo_humanoid(args: SectionArgs) -> dict:
    """Humanoid at brax's full budget: :func:`experiments.bench.mjx_budget.run_section`."""
    return mjx_budget.run_section(args, "mjx_ppo_humanoid", "humanoid")


def run_sac(args: SectionArgs) -> dict:
    """SAC on Hopper at brax's published budget."""
    return mjx_budget.run_section(args, "mjx_sac", "hopper", "sac")


def run_sac_walker2d(args: SectionArgs) -> dict:
    """SAC on Walker2d at brax's published budget."""
    return mjx_budget.run_section(args, "mjx_sac_walker2d", "walker2d", "sac")


def run_seeds(args: SectionArgs) -> dict:
    """8 seeds of Ant PPO in one program vs 1 seed: wall-clock of the compiled programs."""
    name = "hopper" if args.quick else "ant"
    sizes = mjx_budget.QUICK_SIZES if args.quick else mjx_budget.FULL_SIZES
    base = sized(ppo_settings(name), types.SimpleNamespace(**sizes), 10**9)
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


__all__ = ["run_ppo_ant", "run_ppo_humanoid", "run_sac", "run_sac_walker2d", "run_seeds"]
