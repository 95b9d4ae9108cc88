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

A row is one library's program at one seed count (or one PPO variant). The section writes
``rejax_<algo>.json`` with ``complete: false`` after every row, so a run stopped early
keeps what it finished, and the next run resumes from that file: when it is ``complete:
false``, of the same ``--quick`` setting, algorithm, step budget and evaluation episodes,
and every row has a planned variant, its rows (and the kernel counts of the libraries whose
first-seed-count row is kept) are kept and only the missing (seeds, lib, variant) rows run
(:func:`resume_compare`); any other file is overwritten from scratch.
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
    calls_so_far,
    compile_timed,
    have,
    import_rejax,
    median_time,
    read_previous,
    resume,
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
SPEED_GOAL = {"ppo": 1.5, "dqn": 2.0}  # targets: x rejax's throughput at 256 seeds

# Matched hyperparameters: rejax's CartPole settings (rejax's names), constant learning rate.
PPO_HP = dict(
    num_envs=16,
    num_steps=128,
    num_minibatches=8,
    num_epochs=4,
    learning_rate=2.5e-4,
    gamma=0.99,
    gae_lambda=0.95,
    clip_eps=0.2,
    ent_coef=0.01,
    vf_coef=0.5,
    max_grad_norm=0.5,
)
DQN_HP = dict(
    num_envs=1,
    buffer_size=10_000,
    learning_starts=1_000,
    batch_size=64,
    learning_rate=2.5e-4,
    gamma=0.99,
    eps_start=1.0,
    eps_end=0.05,
    exploration_fraction=0.5,
    target_update_freq=500,
    max_grad_norm=10.0,
)


def ppo_config(total_steps: int, **overrides) -> ppo.PPOConfig:
    hp = PPO_HP
    return ppo.PPOConfig(
        num_envs=hp["num_envs"],
        unroll_length=hp["num_steps"],
        num_minibatches=hp["num_minibatches"],
        update_epochs=hp["num_epochs"],
        total_timesteps=total_steps,
        learning_rate=hp["learning_rate"],
        gamma=hp["gamma"],
        gae_lambda=hp["gae_lambda"],
        clip_eps=hp["clip_eps"],
        ent_coef=hp["ent_coef"],
        vf_coef=hp["vf_coef"],
        max_grad_norm=hp["max_grad_norm"],
        hidden_sizes=(64, 64),
        activation="tanh",
        anneal_lr=False,
        **overrides,
    )


def dqn_config(total_steps: int) -> dqn.DQNConfig:
    hp = DQN_HP
    return dqn.DQNConfig(
        num_envs=hp["num_envs"],
        total_timesteps=total_steps,
        buffer_size=hp["buffer_size"],
        learning_starts=hp["learning_starts"],
        batch_size=hp["batch_size"],
        learning_rate=hp["learning_rate"],
        gamma=hp["gamma"],
        start_e=hp["eps_start"],
        end_e=hp["eps_end"],
        exploration_fraction=hp["exploration_fraction"],
        tau=1.0,
        target_update_period=hp["target_update_freq"],
        train_frequency=1,
        grad_updates_per_step=1,
        max_grad_norm=hp["max_grad_norm"],
        double_dqn=True,
        hidden_sizes=(64, 64),
        activation="silu",
    )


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
    common = dict(
        env="CartPole-v1", total_timesteps=steps, eval_freq=steps, skip_initial_evaluation=True
    )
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


Key = tuple[int, str, str]  # (seeds, lib, variant) of a row


def _key(row: dict) -> Key:
    return row.get("seeds"), row.get("lib"), row.get("variant")


def plan(
    algo: str, seeds: tuple[int, ...], libs: tuple[str, ...], variant_seeds: int
) -> tuple[list[Key], dict[str, dict]]:
    """``(rows planned, overrides of each variant)``: every lib at every seed count
    (variant ``default``), then for PPO each of :func:`ppo_variants` (jaxrl only)."""
    variants = {"default": {}}
    if algo == "ppo":
        variants |= {",".join(f"{k}={v}" for k, v in o.items()): o for o in ppo_variants()}
    planned = [(n, lib, "default") for n in seeds for lib in libs]
    planned += [(variant_seeds, "jaxrl", v) for v in variants if v != "default"]
    return planned, variants


def sizes(algo: str, quick: bool) -> dict:
    """The section's top-level fields that fix the size of every row."""
    return {
        "algo": algo,
        "env": "CartPole-v1",
        "steps_per_seed": (QUICK["steps"] if quick else STEPS)[algo],
        "eval_episodes": QUICK["eval_episodes"] if quick else EVAL_EPISODES,
    }


def resume_compare(
    previous, quick: bool, header: dict, planned: list[Key]
) -> tuple[list[dict], list[Key], dict]:
    """``(rows kept, (seeds, lib, variant) left to run, kernels kept)`` of a run of
    :func:`sizes` ``header`` that plans the rows ``planned``. An unfinished earlier run of the
    section (``previous``: its JSON, None if none) with the same ``quick`` and sizes, whose
    rows all have this algorithm, step budget and a planned variant, is continued
    (:func:`experiments.bench.common.resume`); anything else starts afresh.

    Kernel counts are measured on a lib's row at the first seed count: a lib keeps its
    earlier counts when that row is kept (and has none if the earlier run recorded none)."""
    size = (header["algo"], header["steps_per_seed"])
    variants = {v for _, _, v in planned}

    def matches(r: dict) -> bool:
        return (r.get("algo"), r.get("steps_per_seed")) == size and r.get("variant") in variants

    rows, todo = resume(previous, quick, matches, _key, planned, **header)
    kept = {_key(r) for r in rows}
    old = previous.get("kernels") if rows else None
    kernels = {
        lib: k
        for lib, k in (old if isinstance(old, dict) else {}).items()
        if (planned[0][0], lib, "default") in kept
    }
    return rows, todo, kernels


def compare(algo: str, args: SectionArgs) -> dict:
    """Section ``rejax_<algo>``: the planned rows (:func:`plan`) not kept from an unfinished
    earlier run (:func:`resume_compare`), with the section's JSON written after every row."""
    seeds = QUICK["seeds"] if args.quick else SEEDS
    header = sizes(algo, args.quick)
    steps, episodes = header["steps_per_seed"], header["eval_episodes"]
    with_peer = have("rejax")
    if args.quick and not with_peer:
        note = "skipped: no rejax (jaxrl only)"
    else:
        note = None if with_peer else "rejax missing: jaxrl only"
    section, libs = f"rejax_{algo}", ("jaxrl", "rejax") if with_peer else ("jaxrl",)
    n_variant = QUICK["variant_seeds"] if args.quick else VARIANT_SEEDS
    planned, variants = plan(algo, seeds, libs, n_variant)
    path = args.out / f"{section}.json"
    previous = read_previous(path)
    rows, todo, kernels = resume_compare(previous, args.quick, header, planned)
    calls = calls_so_far(previous, bool(rows))
    print(
        f"[{section}] kept {len(rows)} rows of {path}; to run (seeds, lib, variant): {todo}",
        flush=True,
    )
    for n, lib, variant in todo:
        if lib == "jaxrl":
            fn = ours(algo, steps, episodes, **variants[variant])
        else:
            fn = peer(algo, steps, episodes)
        # 16+ seeds: one timed call (a run of several seconds; no warm-up)
        row, compiled = time_program(fn, n, 1 if args.quick or n >= 16 else 2)
        row.update(algo=algo, lib=lib, variant=variant, steps_per_seed=steps)
        row["env_steps_per_s"] = n * steps / row["run_s"]
        rows.append(row)
        print(
            f"{algo} {lib:5s} {variant} seeds={n:5d} compile {row['compile_s']:5.1f}s run "
            f"{row['run_s']:7.3f}s greedy {row['greedy_return_mean']:.1f}",
            flush=True,
        )
        if (n, variant) == (seeds[0], "default"):
            kernels[lib] = kernel_counts(algo, compiled)
        done = sorted({k[0] for k in map(_key, rows) if k[1:] == ("jaxrl", "default")})
        write_partial(
            args,
            section,
            {
                **header,
                "rows": rows,
                "kernels": kernels,
                "targets": targets(algo, rows, done),
                "calls": calls,
            },
        )
    result = {
        **header,
        "rows": rows,
        "kernels": kernels,
        "targets": targets(algo, rows, seeds),
        "calls": calls,
    }
    if note:
        result["note"] = note
    result["complete"] = with_peer
    _plot(rows, args.out / f"{section}.png")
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
            f"{algo.upper()} throughput vs rejax, {n} seeds",
            f">= {goal}x",
            speed,
            None if speed is None else speed >= goal,
        ),
        f"{algo}_never_slower": target(
            f"{algo.upper()} never slower than rejax (min ratio over seed counts)",
            ">= 1.0x",
            min(ratios) if ratios else None,
            min(ratios) >= 1.0 if ratios else None,
        ),
    }
    best = max(
        (r for r in rows if r["lib"] == "jaxrl" and r["seeds"] == n),
        key=lambda r: r["greedy_return_mean"],
    )
    theirs = theirs_n["greedy_return_mean"] if theirs_n else None
    out[f"{algo}_return_{n}"] = target(
        f"{algo.upper()} final greedy return at rejax's settings, {n} seeds (default scheme)",
        ">= rejax",
        ours_n["greedy_return_mean"] if theirs else None,
        ours_n["greedy_return_mean"] >= theirs if theirs else None,
        peer=theirs,
    )
    if best["variant"] != "default" or algo == "ppo":
        out[f"{algo}_return_{n}_best"] = target(
            f"{algo.upper()} final greedy return, best jaxrl variant ({best['variant']})",
            ">= rejax",
            best["greedy_return_mean"] if theirs else None,
            best["greedy_return_mean"] >= theirs if theirs else None,
            peer=theirs,
        )
    return out


def _plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    for lib in ("jaxrl", "rejax"):
        rs = sorted(
            (r for r in rows if r["lib"] == lib and r["variant"] == "default"),
            key=lambda r: r["seeds"],
        )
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
    "plan",
    "ppo_config",
    "resume_compare",
    "run_dqn",
    "run_ppo",
    "sizes",
]
