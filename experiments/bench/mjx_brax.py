"""jaxrl's PPO / SAC vs brax's trainers on the MJX envs: same settings, budget and device.

For each env both libraries train from :mod:`experiments.mjx.configs` (brax's published
settings, the budget set by the caller) split the same way, into ``epochs`` training
epochs of equal size (brax: ``num_evals = epochs + 1``; jaxrl: ``trainer.run(carry, k)``
chunks of ``k`` updates). Reported per run:

* steady-state env steps / s: the last epoch (compilation is in the first one);
* compile time: jaxrl ``lower().compile()`` of ``init`` + one epoch; brax (whose trainer
  hides it) the time of all epochs in excess of the last one;
* time to the end of the first epoch from the start of the call (setup, compile, brax's
  initial evaluation included) and the whole call's wall time;
* evaluation return: ``eval_episodes`` episodes with the deterministic policy after
  training (brax: its own evaluator, ``deterministic_eval=True``; jaxrl:
  ``jaxrl.evaluate`` on the greedy policy).

Both PPOs use brax's policy distribution (a tanh-squashed Normal whose scale the network
outputs per state; jaxrl: ``policy_distribution="tanh_normal"``, set by
:mod:`experiments.mjx.configs`). They still differ in details neither library lets you
switch (brax: GAE per unroll; jaxrl: GAE over all unrolls of an update, minibatches of
shuffled transitions); networks are the same sizes (``hidden_sizes`` for policy and value
in both).

brax 0.14.2's trainers call ``jax.device_put_replicated`` / ``jax.device_put_sharded``,
removed in jax 0.11: :func:`patch_jax_for_brax` puts equivalents (stack, then an identity
``jax.pmap``) on the ``jax`` module before brax's trainers run (also on older jax, so the
CPU smoke run exercises the same code).

:func:`bench_ppo` / :func:`bench_sac` return one row per library named in ``impls`` (both by
default); :func:`env_steps` tells, without running anything, the ``env_steps`` each row will
record. The sections of :mod:`experiments.bench.mjx_ppo` (``mjx_ppo_ant``,
``mjx_ppo_humanoid``, ``mjx_sac``) run these comparisons at fixed budgets, one library at a
time.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments.mjx.configs import BraxPPO, BraxSAC
from experiments.mjx.train import evaluate_greedy
from jaxrl.agents import ppo, sac

BRAX_PMAP_AXIS = "i"  # brax.training.agents.{ppo,sac}.train._PMAP_AXIS_NAME
IMPLS = ("jaxrl", "brax")  # the two libraries, in the order their rows come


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


def _brax_env(name: str):
    from brax import envs as brax_envs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return brax_envs.get_environment(name, backend="mjx")


def _epoch_updates(num_timesteps: int, epochs: int, steps_per_update: int) -> int:
    """brax's ``num_training_steps_per_epoch``: ceil(steps / (epochs * steps per update))."""
    return max(1, math.ceil(num_timesteps / (epochs * steps_per_update)))


def run_jaxrl(
    trainer,
    policy,
    env,
    params,
    k: int,
    epochs: int,
    steps_per_update: int,
    eval_episodes: int,
    seed: int,
) -> dict:
    """jaxrl: AOT-compile ``init`` and a ``k``-update epoch, run ``epochs`` epochs, evaluate."""
    t_start = time.perf_counter()
    key = jax.random.key(seed)
    init = jax.jit(trainer.init).lower(key).compile()
    carry_shape = jax.eval_shape(trainer.init, key)
    epoch = jax.jit(lambda c: trainer.run(c, k)).lower(carry_shape).compile()
    compile_s = time.perf_counter() - t_start
    carry = jax.block_until_ready(init(key))
    epoch_s, returns = [], []
    for _ in range(epochs):
        t0 = time.perf_counter()
        carry, metrics = jax.block_until_ready(epoch(carry))
        epoch_s.append(time.perf_counter() - t0)
        returns.append(float(np.nanmean(np.asarray(metrics["episode_return"]))))
        if len(epoch_s) == 1:
            first_epoch_done_s = time.perf_counter() - t_start
    train_done = time.perf_counter()
    carries = jax.tree.map(lambda x: x[None], carry)
    eval_return = float(
        evaluate_greedy(policy, env, params, carries, jax.random.key(seed + 1), eval_episodes)[0]
    )
    return {
        "compile_s": compile_s,
        "epoch_s": epoch_s,
        "steady_env_steps_per_s": k * steps_per_update / epoch_s[-1],
        "time_to_first_epoch_s": first_epoch_done_s,
        "train_wall_s": train_done - t_start,
        "eval_s": time.perf_counter() - train_done,
        "env_steps": k * steps_per_update * epochs,
        "train_episode_return": returns[-1],
        "eval_return": eval_return,
    }


def run_brax(train_fn, epochs: int, seed: int = 0, **kwargs: Any) -> dict:
    """brax: ``train_fn(num_evals=epochs + 1, seed=seed, ...)``, timed through ``progress_fn``."""
    events = []
    t_start = time.perf_counter()

    def progress(step, metrics):
        events.append(
            (time.perf_counter() - t_start, int(step), {k: float(v) for k, v in metrics.items()})
        )

    train_fn(num_evals=epochs + 1, progress_fn=progress, seed=seed, **kwargs)
    wall = time.perf_counter() - t_start
    epochs_m = [m for _, step, m in events if step > 0]
    # training/walltime is cumulative over epochs (evaluations excluded).
    walltimes = [m["training/walltime"] for m in epochs_m]
    epoch_s = list(np.diff([0.0] + walltimes))
    # brax evaluates at step 0 and after every epoch (eval/walltime is cumulative): the
    # first epoch ended before its evaluation; the initial evaluation is counted in.
    t_first, initial = next(t for t, step, _ in events if step > 0), events[0][2]
    first_epoch_done = t_first - (
        epochs_m[0].get("eval/walltime", 0.0) - initial.get("eval/walltime", 0.0)
    )
    return {
        "compile_s": float(sum(e - epoch_s[-1] for e in epoch_s)),  # excess over steady
        "epoch_s": [float(e) for e in epoch_s],
        "steady_env_steps_per_s": epochs_m[-1]["training/sps"],
        "time_to_first_epoch_s": first_epoch_done,
        "train_wall_s": wall,
        "env_steps": events[-1][1],
        "eval_return": epochs_m[-1]["eval/episode_reward"],
    }


def _ppo_sizes(settings: BraxPPO, epochs: int) -> tuple[ppo.PPOConfig, int]:
    """jaxrl's config and the updates per epoch ``k`` of both libraries (``k * epochs``
    updates in all)."""
    k = _epoch_updates(settings.num_timesteps, epochs, settings.steps_per_update)
    return settings.ppo_config(total_timesteps=k * epochs * settings.steps_per_update), k


def _sac_sizes(settings: BraxSAC, epochs: int) -> tuple[sac.SACConfig, int, int]:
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


def env_steps(settings: BraxPPO | BraxSAC, epochs: int) -> dict[str, int]:
    """``{impl: env steps}``: what each library's row of :func:`bench_ppo` /
    :func:`bench_sac` records as ``env_steps`` for ``settings`` in ``epochs`` epochs."""
    if isinstance(settings, BraxSAC):
        _, k, total = _sac_sizes(settings, epochs)
        return {"jaxrl": k * epochs * settings.num_envs, "brax": total}
    _, k = _ppo_sizes(settings, epochs)
    return dict.fromkeys(IMPLS, k * epochs * settings.steps_per_update)


def _ours(learner, config, name, episode_length, k, epochs, steps_per_update, episodes, seed):
    """jaxrl's run of ``learner`` (module ``ppo`` or ``sac``): :func:`run_jaxrl` on ``name``."""
    env, params = envs.make(name, max_steps=episode_length)
    trainer = learner.make_train(config, env, params)
    policy = learner.make_policy(config, env, params)
    return run_jaxrl(trainer, policy, env, params, k, epochs, steps_per_update, episodes, seed)


def bench_ppo(
    name: str,
    settings: BraxPPO,
    epochs: int,
    eval_episodes: int,
    seed: int = 0,
    impls: tuple[str, ...] = IMPLS,
) -> list[dict]:
    """One row per library in ``impls`` (jaxrl's first): PPO on ``name`` with ``seed``."""
    config, k = _ppo_sizes(settings, epochs)
    rows = []
    if "jaxrl" in impls:
        ours = _ours(ppo, config, name, settings.episode_length, k, epochs,
                     settings.steps_per_update, eval_episodes, seed)  # fmt: skip
        rows.append(dict(algo="ppo", env=name, impl="jaxrl", seed=seed, **ours))
    if "brax" not in impls:
        return rows

    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as brax_ppo
    from flax import linen

    network = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=settings.hidden_sizes,
        value_hidden_layer_sizes=settings.hidden_sizes,
        activation=getattr(linen, settings.activation),
    )
    theirs = run_brax(
        brax_ppo.train,
        epochs,
        seed,
        environment=_brax_env(name),
        network_factory=network,
        num_eval_envs=eval_episodes,
        deterministic_eval=True,
        **settings.brax_kwargs(num_timesteps=k * epochs * settings.steps_per_update),
    )
    return rows + [dict(algo="ppo", env=name, impl="brax", seed=seed, **theirs)]


def bench_sac(
    name: str,
    settings: BraxSAC,
    epochs: int,
    eval_episodes: int,
    seed: int = 0,
    impls: tuple[str, ...] = IMPLS,
) -> list[dict]:
    """One row per library in ``impls`` (jaxrl's first): SAC on ``name`` with ``seed``."""
    config, k_ours, total = _sac_sizes(settings, epochs)
    rows = []
    if "jaxrl" in impls:
        ours = _ours(sac, config, name, settings.episode_length, k_ours, epochs,
                     settings.num_envs, eval_episodes, seed)  # fmt: skip
        rows.append(dict(algo="sac", env=name, impl="jaxrl", seed=seed, **ours))
    if "brax" not in impls:
        return rows

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac

    network = functools.partial(
        sac_networks.make_sac_networks, hidden_layer_sizes=settings.hidden_sizes
    )
    theirs = run_brax(
        brax_sac.train,
        epochs,
        seed,
        environment=_brax_env(name),
        network_factory=network,
        num_eval_envs=eval_episodes,
        deterministic_eval=True,
        **settings.brax_kwargs(num_timesteps=total),
    )
    return rows + [dict(algo="sac", env=name, impl="brax", seed=seed, **theirs)]


__all__ = [
    "IMPLS",
    "bench_ppo",
    "bench_sac",
    "env_steps",
    "patch_jax_for_brax",
    "run_brax",
    "run_jaxrl",
]
