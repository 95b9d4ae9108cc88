"""PPO and DQN on CartPole-v1: jaxrl vs rejax at 1, 16, 256 and 1,024 seeds (sections
``rejax_ppo`` and ``rejax_dqn``).

For each seed count both libraries train that many seeds as one ``jit(vmap(train))`` program
with rejax's CartPole hyperparameters (:data:`PPO_HP` / ``DQN_HP``)
and the same step budget, then evaluate the final policies *with the same evaluator*
(:func:`jaxrl.evaluate.evaluate` on jaxrl's CartPole-v1, 128 episodes, inside the program):
greedy (argmax) and, for PPO, sampled from the policy. rejax's own evaluation (sampled PPO
actions; epsilon 0.005 for DQN; on gymnax's CartPole) is reported as well. Compile time
(``lower().compile()``) is apart from the run time (up to 16 seeds: a warm-up call, then
the median of 2 calls; 256 and 1,024 seeds: one call of the compiled program); throughput
ratio = rejax run time / jaxrl run time.

Variants of jaxrl's PPO run at 256 seeds (:data:`PPO_VARIANTS`, where the installed
``PPOConfig`` has the fields): ``clip_value_loss=True`` clips the value loss as rejax (and
CleanRL's ``clip_vloss``) do.

Kernel counts (:mod:`experiments.bench.hlo`) come from the compiled one-seed programs of both
libraries: kernels per environment step (the rollout loop, ``num_steps`` iterations) and per
SGD step (the minibatch loop) for PPO; per iteration of the training loop for DQN.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments.bench.common import (
    SectionArgs,
    Skip,
    compile_timed,
    have,
    import_rejax,
    median_time,
    target,
    write_partial,
)
from experiments.bench.hlo import kernels_per_iteration, loop_kernels
from jaxrl.agents import dqn, ppo
from jaxrl.evaluate import evaluate

SEEDS = (1, 16, 256, 1024)
STEPS = {"ppo": 500_000, "dqn": 100_000}
QUICK = dict(seeds=(2,), steps={"ppo": 4096, "dqn": 1_200}, eval_episodes=4, variant_seeds=2)
EVAL_EPISODES, MAX_STEPS, VARIANT_SEEDS = 128, 500, 256
SPEED_GOAL = {"ppo": 1.5, "dqn": 2.0}  # issue 12: x rejax's throughput at 256 seeds

# Matched hyperparameters: rejax's CartPole settings (rejax's names), constant learning rate.
PPO_HP = dict(num_envs=16, num_steps=128, num_minibatches=8, num_epochs=4, learning_rate=2.5e-4,
              gamma=0.99, gae_lambda=0.95, clip_eps=0.2, ent_coef=0.01, vf_coef=0.5,
              max_grad_norm=0.5)  # fmt: skip
DQN_HP = dict(num_envs=1, buffer_size=10_000, learning_starts=1_000, batch_size=64,
              learning_rate=2.5e-4, gamma=0.99, eps_start=1.0, eps_end=0.05,
              exploration_fraction=0.5, target_update_freq=500, max_grad_norm=10.0)  # fmt: skip


def ppo_config(total_steps: int, **overrides) -> ppo.PPOConfig:
    hp = PPO_HP
    return ppo.PPOConfig(
        num_envs=hp["num_envs"], unroll_length=hp["num_steps"],
        num_minibatches=hp["num_minibatches"], update_epochs=hp["num_epochs"],
        total_timesteps=total_steps, learning_rate=hp["learning_rate"], gamma=hp["gamma"],
        gae_lambda=hp["gae_lambda"], clip_eps=hp["clip_eps"], ent_coef=hp["ent_coef"],
        vf_coef=hp["vf_coef"], max_grad_norm=hp["max_grad_norm"], hidden_sizes=(64, 64),
        activation="tanh", anneal_lr=False, **overrides,
    )  # fmt: skip


def dqn_config(total_steps: int) -> dqn.DQNConfig:
    hp = DQN_HP
    return dqn.DQNConfig(
        num_envs=hp["num_envs"], total_timesteps=total_steps, buffer_size=hp["buffer_size"],
        learning_starts=hp["learning_starts"], batch_size=hp["batch_size"],
        learning_rate=hp["learning_rate"], gamma=hp["gamma"], start_e=hp["eps_start"],
        end_e=hp["eps_end"], exploration_fraction=hp["exploration_fraction"], tau=1.0,
        target_update_period=hp["target_update_freq"], train_frequency=1,
        grad_updates_per_step=1, max_grad_norm=hp["max_grad_norm"], double_dqn=True,
        hidden_sizes=(64, 64), activation="silu",
    )  # fmt: skip


# jaxrl PPO variants at rejax's settings (PPOConfig fields; run where the installed jaxrl
# has them): value-loss clipping, one of the two differences that close the return gap
# (docs/benchmarks.md; the other, the initialisation, has no option).
PPO_VARIANTS = ({"clip_value_loss": True},)


def ppo_variants() -> list[dict]:
    fields = {f.name for f in dataclasses.fields(ppo.PPOConfig)}
    return [v for v in PPO_VARIANTS if set(v) <= fields]


def _evaluator(episodes: int) -> Callable:
    env, params = envs.make("CartPole-v1")

    def mean_return(act, key):  # act(obs, key) -> action
        return evaluate(act, env, params, key, episodes, MAX_STEPS).returns.mean()

    return mean_return


def ours(algo: str, steps: int, episodes: int, **overrides) -> Callable:
    """``run(key) -> {"greedy", "sampled"}`` of jaxrl's learner (train + evaluate)."""
    env, params = envs.make("CartPole-v1")
    mod, config = (
        (ppo, ppo_config(steps, **overrides)) if algo == "ppo" else (dqn, dqn_config(steps))
    )
    trainer, act = mod.make_train(config, env, params), mod.make_policy(config, env, params)
    mean_return = _evaluator(episodes)

    def run(key):
        k_train, k_greedy, k_sampled = jax.random.split(key, 3)
        carry, _ = trainer(k_train)
        out = {"greedy": mean_return(lambda o, k: act(carry, o), k_greedy)}
        if algo == "ppo":
            out["sampled"] = mean_return(lambda o, k: act(carry, o, k), k_sampled)
        return out

    return run


def peer(algo: str, steps: int, episodes: int) -> Callable:
    """The same for rejax: its trainer, then jaxrl's evaluator on its greedy/sampled policy."""
    rejax = import_rejax()
    common = dict(env="CartPole-v1", total_timesteps=steps, eval_freq=steps,
                  skip_initial_evaluation=True)  # fmt: skip
    if algo == "ppo":
        hp = dict(PPO_HP, agent_kwargs={"activation": "tanh", "hidden_layer_sizes": (64, 64)})
        agent = rejax.PPO.create(**common, **hp)
    else:
        hp = dict(DQN_HP, agent_kwargs={"activation": "swish"})  # rejax fixes 64x64
        hp["fill_buffer"] = hp.pop("learning_starts")
        agent = rejax.DQN.create(**common, **hp, polyak=0.0, ddqn=True)
    mean_return = _evaluator(episodes)

    def run(key):
        k_train, k_greedy, k_sampled = jax.random.split(key, 3)
        ts, (_, own_returns) = agent.train(k_train)
        out = {"own_eval": own_returns[-1].mean()}
        if algo == "ppo":
            p = ts.actor_ts.params

            def dist(o):
                return agent.actor.apply(p, o[None], method="_action_dist")

            out["greedy"] = mean_return(lambda o, k: dist(o).mode()[0], k_greedy)
            out["sampled"] = mean_return(lambda o, k: dist(o).sample(seed=k)[0], k_sampled)
        else:
            p = ts.q_ts.params
            q = lambda o: agent.agent.apply(p, o[None])[0]  # noqa: E731
            out["greedy"] = mean_return(lambda o, k: jnp.argmax(q(o)).astype(jnp.int32), k_greedy)
        return out

    return run


def time_program(fn: Callable, seeds: int, repeats: int) -> tuple[dict, object]:
    """Compile and time ``jit(vmap(fn))`` over ``seeds`` keys; returns (row, compiled)."""
    keys = jax.random.split(jax.random.key(0), seeds)
    compiled, compile_s = compile_timed(jax.vmap(fn), keys)
    if repeats > 1:
        jax.block_until_ready(compiled(keys))  # warm-up (first-call allocations)
    run_s, out = median_time(lambda: compiled(keys), repeats)
    row = {"seeds": seeds, "compile_s": compile_s, "run_s": run_s, "repeats": repeats}
    for k, v in out.items():
        v = np.asarray(v, np.float64)
        row[f"{k}_return_mean"], row[f"{k}_return_min"] = float(v.mean()), float(v.min())
    return row, compiled


def kernel_counts(algo: str, compiled) -> dict:
    counts = loop_kernels(compiled)
    if algo == "ppo":
        per = {
            "per_env_step": kernels_per_iteration(counts, PPO_HP["num_steps"]),
            "per_sgd_step": kernels_per_iteration(counts, PPO_HP["num_minibatches"]),
        }
    else:
        longest = max(counts["loops"], key=lambda lp: lp["trip_count"] or 0, default=None)
        per = {"per_train_iteration": longest["kernels"] if longest else None}
    loops = sorted(counts["loops"], key=lambda lp: -(lp["trip_count"] or 0))
    return {**per, "entry_kernels": counts["entry_kernels"], "loops": loops[:12]}


def compare(algo: str, args: SectionArgs) -> dict:
    seeds = QUICK["seeds"] if args.quick else SEEDS
    steps = (QUICK["steps"] if args.quick else STEPS)[algo]
    episodes = QUICK["eval_episodes"] if args.quick else EVAL_EPISODES
    with_peer = have("rejax")
    if args.quick and not with_peer:
        note = "skipped: no rejax (jaxrl only)"
    else:
        note = None if with_peer else "rejax missing: jaxrl only"
    libs = {"jaxrl": lambda: ours(algo, steps, episodes)}
    if with_peer:
        libs["rejax"] = lambda: peer(algo, steps, episodes)
    rows, kernels = [], {}
    for n in seeds:
        for lib, build in libs.items():
            # 16+ seeds: one timed call (a run of several seconds; no warm-up)
            row, compiled = time_program(build(), n, 1 if args.quick or n >= 16 else 2)
            row.update(algo=algo, lib=lib, variant="default", steps_per_seed=steps)
            row["env_steps_per_s"] = n * steps / row["run_s"]
            rows.append(row)
            print(f"{algo} {lib:5s} seeds={n:5d} compile {row['compile_s']:5.1f}s run "
                  f"{row['run_s']:7.3f}s greedy {row['greedy_return_mean']:.1f}", flush=True)  # fmt: skip
            if n == seeds[0]:
                kernels[lib] = kernel_counts(algo, compiled)
            done = sorted({r["seeds"] for r in rows if r["lib"] == "jaxrl"})
            write_partial(args, f"rejax_{algo}", {
                "algo": algo, "env": "CartPole-v1", "steps_per_seed": steps,
                "eval_episodes": episodes, "rows": rows, "kernels": kernels,
                "targets": targets(algo, rows, done)})  # fmt: skip
    if algo == "ppo":
        n = QUICK["variant_seeds"] if args.quick else VARIANT_SEEDS
        for overrides in ppo_variants():
            name = ",".join(f"{k}={v}" for k, v in overrides.items())
            row, _ = time_program(ours(algo, steps, episodes, **overrides), n, 1)
            row.update(algo=algo, lib="jaxrl", variant=name, steps_per_seed=steps)
            row["env_steps_per_s"] = n * steps / row["run_s"]
            rows.append(row)
            print(f"ppo jaxrl {name} seeds={n} greedy "
                  f"{row['greedy_return_mean']:.1f} sampled {row['sampled_return_mean']:.1f}")  # fmt: skip
    result = {"algo": algo, "env": "CartPole-v1", "steps_per_seed": steps,
              "eval_episodes": episodes, "rows": rows, "kernels": kernels,
              "targets": targets(algo, rows, seeds)}  # fmt: skip
    if note:
        result["note"] = note
    result["complete"] = with_peer
    _plot(rows, args.out / f"rejax_{algo}.png")
    return result


def _pick(rows, lib, n, variant="default"):
    hits = [r for r in rows if (r["lib"], r["seeds"], r["variant"]) == (lib, n, variant)]
    return hits[0] if hits else None


def targets(algo: str, rows: list[dict], seeds) -> dict:
    n = 256 if 256 in seeds else seeds[-1]
    ours_n, theirs_n = _pick(rows, "jaxrl", n), _pick(rows, "rejax", n)
    ratios = [
        _pick(rows, "rejax", s)["run_s"] / _pick(rows, "jaxrl", s)["run_s"]
        for s in seeds
        if _pick(rows, "rejax", s)
    ]
    speed = theirs_n["run_s"] / ours_n["run_s"] if theirs_n else None
    goal = SPEED_GOAL[algo]
    out = {
        f"{algo}_speed_{n}": target(
            f"{algo.upper()} throughput vs rejax, {n} seeds", f">= {goal}x",
            speed, None if speed is None else speed >= goal),
        f"{algo}_never_slower": target(
            f"{algo.upper()} never slower than rejax (min ratio over seed counts)", ">= 1.0x",
            min(ratios) if ratios else None, min(ratios) >= 1.0 if ratios else None),
    }  # fmt: skip
    best = max(
        (r for r in rows if r["lib"] == "jaxrl" and r["seeds"] == n),
        key=lambda r: r["greedy_return_mean"],
    )
    theirs = theirs_n["greedy_return_mean"] if theirs_n else None
    out[f"{algo}_return_{n}"] = target(
        f"{algo.upper()} final greedy return at rejax's settings, {n} seeds (default scheme)",
        ">= rejax", ours_n["greedy_return_mean"] if theirs else None,
        ours_n["greedy_return_mean"] >= theirs if theirs else None, peer=theirs)  # fmt: skip
    if best["variant"] != "default" or algo == "ppo":
        out[f"{algo}_return_{n}_best"] = target(
            f"{algo.upper()} final greedy return, best jaxrl variant ({best['variant']})",
            ">= rejax", best["greedy_return_mean"] if theirs else None,
            best["greedy_return_mean"] >= theirs if theirs else None, peer=theirs)  # fmt: skip
    return out


def _plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    for lib in ("jaxrl", "rejax"):
        rs = sorted((r for r in rows if r["lib"] == lib and r["variant"] == "default"),
                    key=lambda r: r["seeds"])  # fmt: skip
        if rs:
            ax.plot([r["seeds"] for r in rs], [r["env_steps_per_s"] for r in rs], "o-", label=lib)
    ax.set(xscale="log", yscale="log", xlabel="seeds", ylabel="env steps / s")
    ax.set_title(f"{rows[0]['algo'].upper()} CartPole-v1, {jax.devices()[0].device_kind}")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_ppo(args: SectionArgs) -> dict:
    return compare("ppo", args)


def run_dqn(args: SectionArgs) -> dict:
    return compare("dqn", args)


__all__ = [
    "DQN_HP",
    "PPO_HP",
    "Skip",
    "compare",
    "dqn_config",
    "ours",
    "peer",
    "ppo_config",
    "run_dqn",
    "run_ppo",
]
