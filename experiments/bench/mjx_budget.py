"""Sections ``mjx_ppo_ant`` / ``mjx_ppo_humanoid``: jaxrl's PPO against brax's at brax's
published budget, five seeds each, learning curves against env steps and wall-clock.

Settings: :mod:`experiments.mjx.configs` (brax's training notebook: 50M env steps,
``num_evals=10``), so both libraries train :data:`EPOCHS` equal epochs of ``k`` updates
(``k = ceil(50M / (EPOCHS * steps per update))``) and evaluate :data:`EVAL_EPISODES`
episodes of the deterministic policy before training and after every epoch. The work is
split into *units*, each one row of the JSON, run in this order:

* ``jaxrl``: :data:`SEEDS` seeds as **one program**, ``jit(vmap(...))`` over the seeds
  (seed ``i`` trains from ``jax.random.key(i)``, as it would alone). Wall-clock from before
  the ahead-of-time compilation of its programs to the end of the last evaluation.
* ``brax`` seed 0 .. 4: ``brax.training.agents.ppo.train`` as its users run it (its default
  ``network_factory``: policy 4x32, value 5x256, swish; one run after another, each
  compiling its own programs), timed through ``progress_fn`` from the call to its return.
* ``jaxrl_1seed``: one jaxrl seed for :data:`SPEED_EPOCHS` epochs: the single-run steady
  speed and cold compile time (no evaluation).
* ``brax_matched`` seed 0 .. 1: brax with jaxrl's networks (``hidden_sizes`` for policy
  and value): the like-for-like throughput figure.

Per run: the curve (env steps, seconds since the start, greedy return and episode length
per seed, and for jaxrl the training episode return of the epoch), the steady env steps/s
(last epoch, evaluation excluded), the compile time, the final stochastic-policy return and,
for jaxrl, the final return with the exploration noise scaled by :data:`NOISE_SCALES`
(``u = atanh(greedy) + s (atanh(sampled) - atanh(greedy))``, action ``tanh(u)``: 0 is the
greedy policy, 1 the sampled one), which shows whether a greedy policy that falls short
of the sampled one is brittle or broken.

Resumable: the section writes its JSON after every unit (``complete: false``) and a later
run continues an unfinished file of the same sizes, so the units can be spread over several
calls (``calls`` counts them). A unit is not started when its expected time
(:data:`EXPECTED_S`, one H100) does not fit before the deadline in the environment variable
``JAXRL_BENCH_DEADLINE`` (Unix seconds; the GPU report sets it from ``--time-budget``).
No persistent compilation cache is enabled: every run compiles cold, as a user's first run.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
import types
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments.bench import mjx_brax as bmp
from experiments.bench.common import (
    DEADLINE_ENV,
    SectionArgs,
    calls_so_far,
    have,
    read_previous,
    resume,
    target,
    write_partial,
)
from experiments.mjx.configs import BraxPPO, BraxSAC, ppo_settings, sac_settings
from experiments.mjx.train import sized
from jaxrl.agents import ppo, sac
from jaxrl.evaluate import evaluate
from jaxrl.workflow.stats import iqm

SEEDS, MATCHED_SEEDS, EPOCHS, SPEED_EPOCHS, EVAL_EPISODES = 5, 2, 9, 3, 128
NOISE_SCALES = (0.0, 0.1, 0.3, 1.0)
BOOTSTRAP_RESAMPLES = 10_000
# Expected seconds of each unit on one H100 (Ant: measured at this budget, 2026-12-22;
# Humanoid: its single-seed run at this budget, times Ant's 5-seed / 1-seed ratio).
EXPECTED_S = {
    "ant": {"jaxrl": 215, "brax": 152, "jaxrl_1seed": 50, "brax_matched": 135},
    "humanoid": {"jaxrl": 440, "brax": 275, "jaxrl_1seed": 80, "brax_matched": 260},
    # SAC: estimates, not yet measured at this budget
    "sac_hopper": {"jaxrl": 500, "brax": 420, "jaxrl_1seed": 60},
    "sac_walker2d": {"jaxrl": 500, "brax": 420, "jaxrl_1seed": 60},
}
QUICK = dict(env="hopper", steps=160, seeds=2, matched_seeds=1, epochs=2, speed_epochs=2,
             eval_episodes=2)  # fmt: skip
QUICK_SAC = dict(num_timesteps=512, num_envs=8, min_replay_size=64, batch_size=16,
                 grad_updates_per_step=2, hidden_sizes=(16,), episode_length=20)  # fmt: skip
QUICK_SIZES = dict(num_envs=8, batch_size=8, num_minibatches=2, unroll_length=5,
                   episode_length=20, updates_per_batch=None, hidden=[16])  # fmt: skip
FULL_SIZES = dict.fromkeys(QUICK_SIZES)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What one run of a section does: env, sizes, seeds and epochs."""

    section: str
    env: str  # the benchmark's env ("ant"); ``name`` is what runs (``--quick``: hopper)
    name: str
    settings: BraxPPO | BraxSAC
    seeds: int
    matched_seeds: int
    epochs: int
    speed_epochs: int
    eval_episodes: int
    k: int  # jaxrl's updates per epoch
    algo: str = "ppo"  # "ppo" | "sac"
    brax_steps: int | None = None  # SAC: brax's budget (its prefill counted); PPO: env_steps

    @property
    def steps_per_update(self) -> int:
        """Env steps per jaxrl update (SAC: one vectorised step of ``num_envs`` envs)."""
        return self.settings.num_envs if self.algo == "sac" else self.settings.steps_per_update

    @property
    def steps_per_epoch(self) -> int:
        """Env steps per seed of one of jaxrl's epochs."""
        return self.k * self.steps_per_update

    @property
    def env_steps(self) -> int:
        """Env steps per seed of jaxrl's full run."""
        return self.steps_per_epoch * self.epochs

    @property
    def brax_env_steps(self) -> int:
        """The budget brax's trainer is given (SAC: its prefill, then as many epochs)."""
        return self.env_steps if self.brax_steps is None else self.brax_steps

    def units(self, with_brax: bool) -> list[tuple[str, int | None]]:
        brax = [("brax", s) for s in range(self.seeds)] if with_brax else []
        matched = [("brax_matched", s) for s in range(self.matched_seeds)] if with_brax else []
        # brax's SAC networks are jaxrl's sizes already (2x256): no matched runs
        return [
            ("jaxrl", None),
            *brax,
            ("jaxrl_1seed", 0),
            *(matched if self.algo == "ppo" else []),
        ]

    def config(self) -> Any:
        """jaxrl's config of the full run."""
        if self.algo == "sac":  # brax's budget: jaxrl's first epoch also fills the buffer
            return self.settings.sac_config(total_timesteps=self.brax_env_steps)
        return self.settings.ppo_config(total_timesteps=self.env_steps)


def make_plan(section: str, env: str, quick: bool, algo: str = "ppo") -> Plan:
    name = QUICK["env"] if quick else env
    epochs = QUICK["epochs"] if quick else EPOCHS
    brax_steps = None
    if algo == "sac":  # the split of experiments.bench.mjx_brax (brax prefills first)
        settings = dataclasses.replace(sac_settings(name), **(QUICK_SAC if quick else {}))
        _, k, brax_steps = bmp.sac_sizes(settings, epochs)
    else:
        steps = QUICK["steps"] if quick else ppo_settings(env).num_timesteps
        sizes = types.SimpleNamespace(**(QUICK_SIZES if quick else FULL_SIZES))
        settings = sized(ppo_settings(name), sizes, steps)
        k = max(1, math.ceil(settings.num_timesteps / (epochs * settings.steps_per_update)))
    return Plan(
        algo=algo,
        brax_steps=brax_steps,
        section=section,
        env=env,
        name=name,
        settings=settings,
        seeds=QUICK["seeds"] if quick else SEEDS,
        matched_seeds=QUICK["matched_seeds"] if quick else MATCHED_SEEDS,
        epochs=epochs,
        speed_epochs=QUICK["speed_epochs"] if quick else SPEED_EPOCHS,
        eval_episodes=QUICK["eval_episodes"] if quick else EVAL_EPISODES,
        k=k,
    )


# ---------------------------------------------------------------------------------- jaxrl


def _seed_keys(seeds: int, offset: int = 0) -> jax.Array:
    """``[seeds]`` keys ``jax.random.key(offset + i)``: seed ``i`` as it would run alone."""
    return jax.vmap(jax.random.key)(jnp.arange(seeds) + offset)


def _unsquash(a: jax.Array) -> jax.Array:
    return jnp.arctanh(jnp.clip(a, -1.0 + 1e-6, 1.0 - 1e-6))


def _eval_fns(policy, env, params, episodes: int):
    """``(greedy, scaled)``: per-seed ``(mean return, mean episode length)`` of ``episodes``
    episodes; ``greedy(carry, key)`` acts with the deterministic policy, ``scaled(carry,
    key, s)`` with the exploration noise scaled by ``s`` (see the module docstring)."""
    max_steps = int(params.max_steps)

    def summary(act, key):
        result = evaluate(act, env, params, key, episodes, max_steps)
        return jnp.mean(result.returns), jnp.mean(result.lengths.astype(jnp.float32))

    def greedy(carry, key):
        return summary(lambda obs, _: policy(carry, obs), key)

    def scaled(carry, key, s):
        def act(obs, k):
            g = _unsquash(policy(carry, obs))
            return jnp.tanh(g + s * (_unsquash(policy(carry, obs, k)) - g))

        return summary(act, key)

    return greedy, scaled


def _point(t0: float, steps: int, ret, length, train=None) -> dict:
    point = {"env_steps": steps, "wall_s": time.perf_counter() - t0,
             "greedy_return": np.asarray(ret).tolist(), "episode_length": np.asarray(length).tolist()}  # fmt: skip
    if train is not None:
        point["train_return"] = np.asarray(train).tolist()
    return point


def run_jaxrl(plan: Plan) -> dict:
    """The ``jaxrl`` unit: all seeds as one program (see the module docstring)."""
    config, learner = plan.config(), sac if plan.algo == "sac" else ppo
    env, params = envs.make(plan.name, max_steps=plan.settings.episode_length)
    trainer = learner.make_train(config, env, params)
    greedy, scaled = _eval_fns(learner.make_policy(config, env, params), env, params,
                               plan.eval_episodes)  # fmt: skip
    keys, eval_keys = _seed_keys(plan.seeds), _seed_keys(plan.seeds, 1000)
    steps_per_epoch = plan.steps_per_epoch

    t0 = time.perf_counter()
    init = jax.jit(jax.vmap(trainer.init)).lower(keys).compile()
    shape = jax.eval_shape(jax.vmap(trainer.init), keys)
    epoch = jax.jit(jax.vmap(lambda c: trainer.run(c, plan.k)), donate_argnums=0)
    epoch = epoch.lower(shape).compile()
    evaluate_all = jax.jit(jax.vmap(greedy)).lower(shape, eval_keys).compile()
    compile_s = time.perf_counter() - t0

    carry = init(keys)
    curve = [_point(t0, 0, *jax.block_until_ready(evaluate_all(carry, eval_keys)))]
    epoch_s = []
    for e in range(plan.epochs):
        t = time.perf_counter()
        carry, metrics = jax.block_until_ready(epoch(carry))
        epoch_s.append(time.perf_counter() - t)
        with warnings.catch_warnings():  # an epoch in which no episode ended: nan
            warnings.simplefilter("ignore", RuntimeWarning)
            train = np.nanmean(np.asarray(metrics["episode_return"]), axis=1)
        ek = jax.vmap(jax.random.fold_in, in_axes=(0, None))(eval_keys, e + 1)
        curve.append(_point(t0, (e + 1) * steps_per_epoch,
                            *jax.block_until_ready(evaluate_all(carry, ek)), train))  # fmt: skip
    wall = time.perf_counter() - t0

    noise = {}
    scaled_all = jax.jit(jax.vmap(scaled, in_axes=(0, 0, None)))
    for s in NOISE_SCALES:
        ret, length = scaled_all(carry, _seed_keys(plan.seeds, 2000), jnp.float32(s))
        noise[str(s)] = {"return": np.asarray(ret).tolist(), "episode_length": np.asarray(length).tolist()}  # fmt: skip
    final = curve[-1]
    return {
        "impl": "jaxrl",
        "seed": None,
        "seeds": list(range(plan.seeds)),
        "network": f"{len(config.hidden_sizes)}x{config.hidden_sizes[0]}, {config.activation}",
        "env_steps": plan.env_steps,
        "compile_s": compile_s,
        "epoch_s": epoch_s,
        "steady_env_steps_per_s": plan.seeds * steps_per_epoch / epoch_s[-1],
        "train_wall_s": wall,
        "curve": curve,
        "eval_return": final["greedy_return"],
        "eval_episode_length": final["episode_length"],
        "train_return": final["train_return"],
        "stochastic_return": noise["1.0"]["return"],
        "noise_scaled": noise,
    }


def run_jaxrl_1seed(plan: Plan) -> dict:
    """The ``jaxrl_1seed`` unit: one seed, ``speed_epochs`` epochs, no evaluation."""
    learner = sac if plan.algo == "sac" else ppo
    env, params = envs.make(plan.name, max_steps=plan.settings.episode_length)
    trainer = learner.make_train(plan.config(), env, params)
    key = jax.random.key(0)
    t0 = time.perf_counter()
    init = jax.jit(trainer.init).lower(key).compile()
    shape = jax.eval_shape(trainer.init, key)
    epoch = jax.jit(lambda c: trainer.run(c, plan.k), donate_argnums=0).lower(shape).compile()
    compile_s = time.perf_counter() - t0
    carry, epoch_s = init(key), []
    for _ in range(plan.speed_epochs):
        t = time.perf_counter()
        carry, _ = jax.block_until_ready(epoch(carry))
        epoch_s.append(time.perf_counter() - t)
    steps = plan.steps_per_epoch
    return {"impl": "jaxrl_1seed", "seed": 0, "env_steps": plan.env_steps, "compile_s": compile_s,
            "epoch_s": epoch_s, "steady_env_steps_per_s": steps / epoch_s[-1]}  # fmt: skip


# ----------------------------------------------------------------------------------- brax


def run_brax(plan: Plan, seed: int, matched: bool) -> dict:
    """A ``brax`` (its default networks) or ``brax_matched`` (jaxrl's) unit: one seed."""
    from brax.envs import training as brax_training
    from brax.training import acting
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as brax_ppo
    from brax.training.agents.sac import train as brax_sac
    from flax import linen

    s = plan.settings
    extra: dict[str, Any] = {}
    train = brax_sac.train if plan.algo == "sac" else brax_ppo.train
    if plan.algo == "sac":
        network = "brax's make_sac_networks defaults: 2x256, relu"
    elif matched:
        extra["network_factory"] = functools.partial(
            ppo_networks.make_ppo_networks,
            policy_hidden_layer_sizes=s.hidden_sizes,
            value_hidden_layer_sizes=s.hidden_sizes,
            activation=getattr(linen, s.activation),
        )
        network = f"policy and value {len(s.hidden_sizes)}x{s.hidden_sizes[0]}, {s.activation}"
    else:
        network = "brax's make_ppo_networks defaults: policy 4x32, value 5x256, swish"
    environment = bmp.brax_env(plan.name)
    events: list[tuple[float, int, dict]] = []
    t0 = time.perf_counter()

    def progress(step, metrics):
        events.append((time.perf_counter() - t0, int(step),
                       {k: float(v) for k, v in metrics.items()}))  # fmt: skip

    make_policy, params, _ = train(
        environment=environment, num_evals=plan.epochs + 1, progress_fn=progress, seed=seed,
        num_eval_envs=plan.eval_episodes, deterministic_eval=True,
        **s.brax_kwargs(num_timesteps=plan.brax_env_steps), **extra,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    trained = [m for _, step, m in events if step > 0]
    epoch_s = list(np.diff([0.0] + [m["training/walltime"] for m in trained]))
    curve = [{"env_steps": step, "wall_s": t, "greedy_return": [m["eval/episode_reward"]],
              "episode_length": [m["eval/avg_episode_length"]]} for t, step, m in events]  # fmt: skip

    eval_env = brax_training.wrap(environment, episode_length=s.episode_length, action_repeat=1)
    evaluator = acting.Evaluator(
        eval_env, functools.partial(make_policy, deterministic=False),
        num_eval_envs=plan.eval_episodes, episode_length=s.episode_length, action_repeat=1,
        key=jax.random.PRNGKey(seed + 2000),
    )  # fmt: skip
    stochastic = evaluator.run_evaluation(params, training_metrics={})
    return {
        "impl": "brax_matched" if matched else "brax",
        "seed": seed,
        "network": network,
        "env_steps": events[-1][1],
        "compile_s": float(sum(e - epoch_s[-1] for e in epoch_s)),  # excess over steady
        "epoch_s": [float(e) for e in epoch_s],
        "steady_env_steps_per_s": trained[-1]["training/sps"],  # brax's own, last epoch
        "train_wall_s": wall,
        "curve": curve,
        "eval_return": [trained[-1]["eval/episode_reward"]],
        "eval_episode_length": [trained[-1]["eval/avg_episode_length"]],
        "stochastic_return": [float(stochastic["eval/episode_reward"])],
    }


# ------------------------------------------------------------------------------ statistics


def _resample(x, rng: np.random.Generator) -> np.ndarray:
    """``[BOOTSTRAP_RESAMPLES, n]``: the seeds ``x`` resampled with replacement."""
    x = np.asarray(x, np.float64)
    return x[rng.integers(0, x.size, (BOOTSTRAP_RESAMPLES, x.size))]


def _interval(values: np.ndarray) -> tuple[float, float]:
    lo, hi = np.percentile(values, [2.5, 97.5])
    return float(lo), float(hi)


def prob_improvement(x, y) -> np.ndarray | float:
    """P(X > Y) for one draw of each (ties count one half); ``x [..., n]``, ``y [..., m]``."""
    x, y = np.asarray(x, np.float64)[..., :, None], np.asarray(y, np.float64)[..., None, :]
    out = np.mean((x > y) + 0.5 * (x == y), axis=(-2, -1))
    return float(out) if np.ndim(out) == 0 else out


def per_seed(rows: list[dict], impl: str, field: str = "eval_return") -> list[float]:
    return [v for r in rows if r["impl"] == impl for v in r[field]]


def summarize(rows: list[dict]) -> dict:
    """Per implementation: final greedy return IQM and mean with 95% bootstrap CIs, the
    stochastic-policy return, speeds and wall-clock; and P(jaxrl seed > brax seed)."""
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {}
    for impl in ("jaxrl", "brax", "brax_matched"):
        greedy = np.asarray(per_seed(rows, impl), np.float64)
        if not greedy.size:
            continue
        runs = [r for r in rows if r["impl"] == impl]
        out[impl] = {
            "seeds": int(greedy.size),
            "greedy_iqm": float(iqm(greedy)),
            "greedy_iqm_ci": _interval(iqm(_resample(greedy, rng), axis=-1)),
            "greedy_mean": float(greedy.mean()),
            "greedy_mean_ci": _interval(_resample(greedy, rng).mean(axis=-1)),
            "greedy_per_seed": greedy.tolist(),
            "stochastic_mean": float(np.mean(per_seed(rows, impl, "stochastic_return"))),
            "stochastic_per_seed": per_seed(rows, impl, "stochastic_return"),
            "steady_env_steps_per_s": float(np.median([r["steady_env_steps_per_s"] for r in runs])),
            "wall_s_all_seeds": float(sum(r["train_wall_s"] for r in runs)),
            "compile_s": float(np.median([r["compile_s"] for r in runs])),
            "env_steps": min(r["env_steps"] for r in runs),
        }
    speed = [r for r in rows if r["impl"] == "jaxrl_1seed"]
    if speed:
        out["jaxrl_1seed"] = {"steady_env_steps_per_s": speed[0]["steady_env_steps_per_s"],
                              "compile_s": speed[0]["compile_s"]}  # fmt: skip
    if "jaxrl" in out and "brax" in out:
        x, y = (np.asarray(out[i]["greedy_per_seed"]) for i in ("jaxrl", "brax"))
        out["p_jaxrl_beats_brax"] = prob_improvement(x, y)
        # each library's seeds resampled on their own: the stratified bootstrap of Agarwal
        # et al. (2021) with one task
        pairs = prob_improvement(_resample(x, rng), _resample(y, rng))
        out["p_jaxrl_beats_brax_ci"] = _interval(pairs)
    return out


def brittle_seeds(rows: list[dict]) -> list[dict]:
    """jaxrl seeds whose final greedy return is below half their training return."""
    out = []
    for r in rows:
        if r["impl"] != "jaxrl":
            continue
        for seed, g, t in zip(r["seeds"], r["eval_return"], r["train_return"], strict=True):
            if t > 0 and g < 0.5 * t:
                out.append({"seed": seed, "greedy_return": g, "train_return": t})
    return out


def targets(summary: dict, plan_seeds: int, budget_asked: int) -> dict:
    """The issue's targets for one env (pending until both libraries have rows)."""
    ours, theirs = summary.get("jaxrl"), summary.get("brax")
    if ours is None or theirs is None:
        return {}
    seeds = min(ours["seeds"], theirs["seeds"])
    evidence = dict(seeds=seeds, seeds_asked=plan_seeds,
                    budget=min(ours["env_steps"], theirs["env_steps"]), budget_asked=budget_asked)  # fmt: skip
    out = {
        "return_iqm": target(
            "greedy-return IQM vs brax's own setup", ">= brax", ours["greedy_iqm"],
            ours["greedy_iqm"] >= theirs["greedy_iqm"], peer=theirs["greedy_iqm"], **evidence),
    }  # fmt: skip
    if theirs["seeds"] >= plan_seeds:
        wall = ours["wall_s_all_seeds"] / theirs["wall_s_all_seeds"]
        out["wall_all_seeds"] = target(
            f"wall-clock of {ours['seeds']} jaxrl seeds (one program) vs brax's "
            f"{theirs['seeds']} runs", "<= 0.35x", wall, wall <= 0.35)  # fmt: skip
    one = summary.get("jaxrl_1seed")
    if one is not None:
        speed = one["steady_env_steps_per_s"] / theirs["steady_env_steps_per_s"]
        out["speed_per_seed"] = target("steady env steps/s of one seed vs brax's own setup",
                                       ">= 1.2x", speed, speed >= 1.2)  # fmt: skip
    return out


# --------------------------------------------------------------------------------- section


def published_budget(plan: Plan) -> int:
    """brax's published env-step budget of the plan's algorithm on its env."""
    return (sac_settings if plan.algo == "sac" else ppo_settings)(plan.env).num_timesteps


def _deadline() -> float:
    raw = os.environ.get(DEADLINE_ENV)
    return float(raw) if raw else math.inf


def _matches(plan: Plan):
    def ok(r: dict) -> bool:
        return (r.get("env"), r.get("env_steps_planned")) == (plan.name, plan.env_steps)

    return ok


def run_section(args: SectionArgs, section: str, env: str, algo: str = "ppo") -> dict:
    """Run the units of ``section`` not yet in its JSON, as many as fit the deadline."""
    bmp.patch_jax_for_brax()
    plan = make_plan(section, env, args.quick, algo)
    with_brax = have("brax")
    path = args.out / f"{section}.json"
    previous = read_previous(path)
    units = plan.units(with_brax)
    rows, todo = resume(previous, args.quick, _matches(plan),
                        lambda r: (r.get("impl"), r.get("seed")), units)  # fmt: skip
    calls = calls_so_far(previous, bool(rows))
    print(f"[{section}] kept {len(rows)} rows; to run: {todo}", flush=True)
    expected = EXPECTED_S.get(env if algo == "ppo" else f"sac_{env}", {})
    stopped = False
    for impl, seed in todo:
        left = _deadline() - time.time()
        if not args.quick and expected.get(impl, 0) > left:
            print(f"[{section}] {impl} {seed}: expected {expected.get(impl)} s, {left:.0f} s "
                  "left before the deadline: not started", flush=True)  # fmt: skip
            stopped = True
            continue
        if impl == "jaxrl":
            row = run_jaxrl(plan)
        elif impl == "jaxrl_1seed":
            row = run_jaxrl_1seed(plan)
        else:
            row = run_brax(plan, seed, matched=impl == "brax_matched")
        rows.append({"env": plan.name, "env_steps_planned": plan.env_steps, **row})
        print({k: v for k, v in rows[-1].items() if k not in ("curve", "noise_scaled")},
              flush=True)  # fmt: skip
        write_partial(args, section, result(plan, rows, calls, with_brax))
    done = with_brax and not stopped and len(rows) == len(units)
    return {**result(plan, rows, calls, with_brax), "complete": done}


def result(plan: Plan, rows: list[dict], calls: int, with_brax: bool) -> dict:
    summary = summarize(rows)
    out = {
        "algo": plan.algo,
        "env": plan.name,
        "epochs": plan.epochs,
        "updates_per_epoch": plan.k,
        "env_steps_per_seed": plan.env_steps,
        "eval_episodes": plan.eval_episodes,
        "seeds_planned": plan.seeds,
        "settings": dataclasses.asdict(plan.settings),
        "rows": rows,
        "summary": summary,
        "targets": targets(summary, plan.seeds, published_budget(plan)),
        "brittle_seeds": brittle_seeds(rows),
        "matmul_precision": "highest",
        "calls": calls,
    }
    if not with_brax:
        out["note"] = "skipped: no brax (jaxrl only)"
    return out


__all__ = [
    "EPOCHS",
    "EXPECTED_S",
    "SEEDS",
    "Plan",
    "brittle_seeds",
    "iqm",
    "make_plan",
    "prob_improvement",
    "run_section",
    "summarize",
    "targets",
]


# -------------------------------------------------------------------------------- rendering

LABELS = {"jaxrl": "jaxrl (5 seeds, one program)", "brax": "brax, its own networks",
          "brax_matched": "brax, jaxrl's networks", "jaxrl_1seed": "jaxrl, one seed"}  # fmt: skip


def _num(x: float | None, digits: int = 0) -> str:
    return "-" if x is None else f"{x:,.{digits}f}"


def _ci(pair) -> str:
    return f"[{_num(pair[0])}, {_num(pair[1])}]"


def render(js: dict) -> str:
    """Markdown of one section's JSON: the statistics table, the per-run table and the
    per-seed returns (the tables of docs/benchmarks.md)."""
    s = js["summary"]
    head = ("| run | seeds | greedy IQM [95% CI] | greedy mean [95% CI] | stochastic mean | "
            "steady env steps/s, all the run's seeds | wall s, all seeds | compile s |\n|---|---|---|---|---|---|---|---|")  # fmt: skip
    lines = [head]
    for impl in ("jaxrl", "brax", "brax_matched"):
        if impl in s:
            x = s[impl]
            lines.append(
                f"| {LABELS[impl]} | {x['seeds']} | {_num(x['greedy_iqm'])} {_ci(x['greedy_iqm_ci'])} "
                f"| {_num(x['greedy_mean'])} {_ci(x['greedy_mean_ci'])} | {_num(x['stochastic_mean'])} "
                f"| {_num(x['steady_env_steps_per_s'])} | {_num(x['wall_s_all_seeds'], 1)} "
                f"| {_num(x['compile_s'], 1)} |"
            )  # fmt: skip
    if "jaxrl_1seed" in s:
        x = s["jaxrl_1seed"]
        lines.append(f"| {LABELS['jaxrl_1seed']} | 1 | - | - | - | "
                     f"{_num(x['steady_env_steps_per_s'])} | - | {_num(x['compile_s'], 1)} |")  # fmt: skip
    parts = ["\n".join(lines)]
    if "p_jaxrl_beats_brax" in s:
        lo, hi = s["p_jaxrl_beats_brax_ci"]
        parts.append(f"P(a jaxrl seed's greedy return > a brax seed's) = "
                     f"{s['p_jaxrl_beats_brax']:.2f} [{lo:.2f}, {hi:.2f}].")  # fmt: skip
    seeds = ["| run | seed | greedy return | episode length | stochastic return | training return |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in js["rows"]:
        if "eval_return" not in r:
            continue
        ids = r["seeds"] if r["impl"] == "jaxrl" else [r["seed"]]
        train = r.get("train_return") or [None] * len(ids)
        for i, seed in enumerate(ids):
            seeds.append(f"| {LABELS[r['impl']]} | {seed} | {_num(r['eval_return'][i])} | "
                         f"{_num(r['eval_episode_length'][i])} | {_num(r['stochastic_return'][i])} | "
                         f"{_num(train[i])} |")  # fmt: skip
    parts.append("\n".join(seeds))
    noise = [r for r in js["rows"] if r["impl"] == "jaxrl" and "noise_scaled" in r]
    if noise:
        scales = list(noise[0]["noise_scaled"])
        rows = [f"| seed | {' | '.join(f'noise x{x}' for x in scales)} |",
                "|---|" + "---|" * len(scales)]  # fmt: skip
        for i, seed in enumerate(noise[0]["seeds"]):
            cells = [f"{_num(noise[0]['noise_scaled'][x]['return'][i])} "
                     f"({_num(noise[0]['noise_scaled'][x]['episode_length'][i])} steps)"
                     for x in scales]  # fmt: skip
            rows.append(f"| {seed} | {' | '.join(cells)} |")
        parts.append("jaxrl's final policies with the exploration noise scaled (return, mean "
                     "episode length; x0 is the greedy policy, x1 the sampled one):\n\n"
                     + "\n".join(rows))  # fmt: skip
    if js.get("brittle_seeds"):
        bad = ", ".join(f"seed {b['seed']} ({_num(b['greedy_return'])} greedy, "
                        f"{_num(b['train_return'])} training)" for b in js["brittle_seeds"])  # fmt: skip
        parts.append(f"Final greedy return below half the training return: {bad}.")
    return "\n\n".join(parts)


def plot_curves(js: dict, path) -> None:
    """Greedy return against env steps and against wall-clock seconds (compile included),
    median over seeds with the interquartile band, per library; saved as PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    colours = {"jaxrl": "C0", "brax": "C1", "brax_matched": "C2"}
    for impl, colour in colours.items():
        runs = [r for r in js["rows"] if r["impl"] == impl and "curve" in r]
        if not runs:
            continue
        # [points, seeds]: a jaxrl run holds every seed; brax runs one seed each
        steps = np.asarray([p["env_steps"] for p in runs[0]["curve"]], np.float64)
        ret = np.concatenate([[p["greedy_return"] for p in r["curve"]] for r in runs], axis=1)
        wall = np.stack([[p["wall_s"] for p in r["curve"]] for r in runs], axis=1)
        wall = np.repeat(wall, ret.shape[1] // wall.shape[1], axis=1) if impl == "jaxrl" else wall
        q25, q50, q75 = np.percentile(ret, [25, 50, 75], axis=1)
        label = f"{LABELS[impl]} (n={ret.shape[1]})"
        for ax, x in ((axes[0], steps / 1e6), (axes[1], np.median(wall, axis=1))):
            ax.plot(x, q50, color=colour, lw=2, label=label)
            ax.fill_between(x, q25, q75, color=colour, alpha=0.2)
    axes[0].set(xlabel="env steps (millions)", ylabel="greedy return (128 episodes)")
    axes[1].set(xlabel="wall-clock s since the start (compile included)")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"PPO on MJX {js['env']}: median and interquartile range over seeds "
                 f"({js.get('device', '')})", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_expectation(sections: dict[str, dict]) -> str:
    """What to expect of jaxrl's MJX PPO configuration: one row per env (``sections``:
    ``{section name: its JSON}``) with the final greedy IQM and its interval, the range over
    seeds and the wall-clock of all seeds in one program."""
    lines = ["| env | device | seeds | env steps per seed | final greedy return, IQM [95% CI] "
             "| range over seeds | wall-clock of all seeds, compile included |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for js in sections.values():
        x = js["summary"].get("jaxrl")
        if x is None:
            continue
        lines.append(
            f"| {js['env']} | {js.get('device', '-')} | {x['seeds']} | {_num(x['env_steps'])} "
            f"| {_num(x['greedy_iqm'])} {_ci(x['greedy_iqm_ci'])} | {_num(min(x['greedy_per_seed']))}"
            f" - {_num(max(x['greedy_per_seed']))} | {_num(x['wall_s_all_seeds'])} s "
            f"({_num(x['compile_s'])} s compiling) |"
        )  # fmt: skip
    return "\n".join(lines)
