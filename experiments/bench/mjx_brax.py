"""What the MJX benchmark sections need of brax: its trainers made to run on current JAX,
its environments, and how its trainers split a budget into epochs.

brax 0.14.2's trainers call ``jax.device_put_replicated`` / ``jax.device_put_sharded``,
removed in jax 0.11: :func:`patch_jax_for_brax` puts equivalents (stack, then an identity
``jax.pmap``) on the ``jax`` module before brax's trainers run (also on older jax, so the
CPU smoke run exercises the same code). :func:`sac_sizes` splits a SAC budget as brax does
(its prefill first, then equal epochs), so that jaxrl's run gets the same env steps.
The sections themselves are :mod:`experiments.bench.mjx_budget` (PPO and SAC at brax's
published budgets) and :mod:`experiments.bench.mjx_ppo` (seeds in one program).
"""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp

from experiments.mjx.configs import BraxSAC
from jaxrl.agents import sac

BRAX_PMAP_AXIS = "i"  # brax.training.agents.{ppo,sac}.train._PMAP_AXIS_NAME


def patch_jax_for_brax() -> None:
    """Give ``jax`` the two device-placement helpers brax's trainers call (gone in 0.11).

    Both stack the values along a new leading device axis and place them with an identity
    ``jax.pmap`` over brax's axis name ``"i"``, so the arrays carry exactly the sharding
    brax's ``pmap``-ed training epochs return: with any other sharding the second epoch
    sees new input shardings and compiles again.
    """

    def device_put_sharded(shards, devices):
        stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *shards)
        return jax.pmap(lambda x: x, axis_name=BRAX_PMAP_AXIS, devices=devices)(stacked)

    def device_put_replicated(x, devices):
        return device_put_sharded([x] * len(devices), devices)

    jax.device_put_replicated = device_put_replicated
    jax.device_put_sharded = device_put_sharded


def brax_env(name: str):
    from brax import envs as brax_envs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return brax_envs.get_environment(name, backend="mjx")


def _epoch_updates(num_timesteps: int, epochs: int, steps_per_update: int) -> int:
    """brax's ``num_training_steps_per_epoch``: ceil(steps / (epochs * steps per update))."""
    return max(1, math.ceil(num_timesteps / (epochs * steps_per_update)))


def sac_sizes(settings: BraxSAC, epochs: int) -> tuple[sac.SACConfig, int, int]:
    """jaxrl's config, its updates per epoch and brax's env steps in all.

    brax prefills ``min_replay_size`` steps (rounded up to whole vectorised steps), then runs
    ``epochs`` epochs of ``num_envs``-step actor steps; jaxrl's ``total // num_envs`` updates
    (one vectorised env step each, the first epoch also fills the buffer) split into
    ``epochs`` equal epochs (a remainder is not run).
    """
    prefill = math.ceil(settings.min_replay_size / settings.num_envs) * settings.num_envs
    k = _epoch_updates(settings.num_timesteps - prefill, epochs, settings.num_envs)
    total = prefill + k * epochs * settings.num_envs
    config = settings.sac_config(total_timesteps=total)
    return config, config.num_updates // epochs, total


__all__ = ["brax_env", "patch_jax_for_brax", "sac_sizes"]
