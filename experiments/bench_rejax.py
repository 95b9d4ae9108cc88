"""PPO and DQN on CartPole-v1: jaxrl vs rejax, side by side, same device, same hyperparameters.

For each algorithm and each number of seeds, both libraries train that many seeds as one
``jit(vmap(train))`` program with the same hyperparameters and step budget, then evaluate the
final policy on 128 episodes inside the same program (rejax: one evaluation at the end,
``skip_initial_evaluation``). Compile time (``lower().compile()``) is reported apart from
the steady-state run (median of ``--repeats`` calls of the compiled program).

rejax (PyPI ``rejax``, needs ``gymnax<1.0``) is optional: without it only jaxrl is timed.

    python -m experiments.bench_rejax --seeds 1 16 --ppo-steps 50000 --dqn-steps 20000   # CPU
    python -m experiments.bench_rejax --seeds 1 16 256 1024                              # GPU
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs
from jaxrl.agents import dqn, ppo
from jaxrl.evaluate import evaluate

EVAL_EPISODES = 128
MAX_STEPS = 500

# Matched hyperparameters (rejax's CartPole settings, constant learning rate).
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


def jaxrl_ppo(total_steps: int):
    env, params = envs.make("CartPole-v1")
    hp = PPO_HP
    config = ppo.PPOConfig(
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
    )
    trainer = ppo.make_train(config, env, params)
    act = ppo.make_policy(config, env, params)
    return _with_eval(trainer, act, env, params)


def jaxrl_dqn(total_steps: int):
    env, params = envs.make("CartPole-v1")
    hp = DQN_HP
    config = dqn.DQNConfig(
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
        target_update_period=hp["target_update_freq"],  # 1 gradient update per env step
        train_frequency=1,
        grad_updates_per_step=1,
        max_grad_norm=hp["max_grad_norm"],
        double_dqn=True,
        hidden_sizes=(64, 64),
        activation="silu",  # = rejax's swish
    )
    trainer = dqn.make_train(config, env, params)
    act = dqn.make_policy(config, env, params)
    return _with_eval(trainer, act, env, params)


def _with_eval(trainer, act, env, params):
    def run(key):
        train_key, eval_key = jax.random.split(key)
        carry, _ = trainer(train_key)
        res = evaluate(
            lambda o, k: act(carry, o, k), env, params, eval_key, EVAL_EPISODES, MAX_STEPS
        )
        return res.returns.mean()

    return run


def rejax_fn(algo: str, total_steps: int):
    import rejax  # optional peer

    common = dict(
        env="CartPole-v1",
        total_timesteps=total_steps,
        eval_freq=total_steps,
        skip_initial_evaluation=True,
        agent_kwargs={"activation": "tanh" if algo == "ppo" else "swish"},
    )
    if algo == "ppo":
        hp = dict(PPO_HP, agent_kwargs={"activation": "tanh", "hidden_layer_sizes": (64, 64)})
        agent = rejax.PPO.create(**{**common, **hp})
    else:
        hp = dict(DQN_HP)
        hp["fill_buffer"] = hp.pop("learning_starts")
        hp["polyak"] = 0.0
        hp["ddqn"] = True
        agent = rejax.DQN.create(**{**common, **hp})

    def run(key):
        _, (lengths, returns) = agent.train(key)
        return returns[-1].mean()

    return run


def time_program(fn, num_seeds: int, repeats: int) -> dict:
    keys = jax.random.split(jax.random.key(0), num_seeds)
    batched = jax.jit(jax.vmap(fn))
    t0 = time.perf_counter()
    compiled = batched.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(keys))
        times.append(time.perf_counter() - t0)
    returns = np.asarray(out)
    return {
        "compile_s": compile_s,
        "run_s": statistics.median(times),
        "final_return_mean": float(returns.mean()),
        "final_return_min": float(returns.min()),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 16])
    p.add_argument("--algos", nargs="+", default=["ppo", "dqn"], choices=["ppo", "dqn"])
    p.add_argument("--ppo-steps", type=int, default=500_000)
    p.add_argument("--dqn-steps", type=int, default=100_000)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--no-rejax", action="store_true")
    p.add_argument("--out", default="results/bench_rejax")
    args = p.parse_args()

    try:
        import rejax  # noqa: F401

        have_rejax = not args.no_rejax
    except ImportError:
        have_rejax = False
        print("rejax not installed: timing jaxrl only")
    device = jax.devices()[0].device_kind
    print(f"device: {device} ({jax.default_backend()}), jax {jax.__version__}")
    rows = []
    for algo in args.algos:
        steps = args.ppo_steps if algo == "ppo" else args.dqn_steps
        libs = {"jaxrl": jaxrl_ppo if algo == "ppo" else jaxrl_dqn}
        if have_rejax:
            libs["rejax"] = lambda s, a=algo: rejax_fn(a, s)
        for n in args.seeds:
            for lib, build in libs.items():
                res = time_program(build(steps), n, args.repeats)
                row = {"algo": algo, "lib": lib, "seeds": n, "steps_per_seed": steps, **res}
                row["env_steps_per_s"] = n * steps / res["run_s"]
                rows.append(row)
                print(
                    f"{algo:4s} {lib:6s} seeds={n:5d}  compile {res['compile_s']:6.1f}s  "
                    f"run {res['run_s']:7.2f}s  {row['env_steps_per_s']:.3g} steps/s  "
                    f"return {res['final_return_mean']:.1f}",
                    flush=True,
                )
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_rejax.json"), "w") as f:
        json.dump({"device": device, "backend": jax.default_backend(), "rows": rows}, f, indent=1)
    _table(rows)
    _plot(rows, device, os.path.join(args.out, "bench_rejax.png"))


def _table(rows) -> None:
    print("\n| algo | seeds | jaxrl run s | rejax run s | speed-up | jaxrl return | rejax return |")
    print("|---|---|---|---|---|---|---|")
    for algo in sorted({r["algo"] for r in rows}):
        for n in sorted({r["seeds"] for r in rows}):
            ours = [
                r for r in rows if r["algo"] == algo and r["seeds"] == n and r["lib"] == "jaxrl"
            ]
            peer = [
                r for r in rows if r["algo"] == algo and r["seeds"] == n and r["lib"] == "rejax"
            ]
            if not ours:
                continue
            o = ours[0]
            if peer:
                q = peer[0]
                print(
                    f"| {algo} | {n} | {o['run_s']:.2f} | {q['run_s']:.2f} | "
                    f"{q['run_s'] / o['run_s']:.2f}x | {o['final_return_mean']:.1f} | "
                    f"{q['final_return_mean']:.1f} |"
                )
            else:
                print(
                    f"| {algo} | {n} | {o['run_s']:.2f} | - | - | {o['final_return_mean']:.1f} | - |"
                )


def _plot(rows, device: str, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos = sorted({r["algo"] for r in rows})
    fig, axes = plt.subplots(1, len(algos), figsize=(5 * len(algos), 4), squeeze=False)
    for ax, algo in zip(axes[0], algos, strict=True):
        for lib in ("jaxrl", "rejax"):
            rs = sorted(
                (r for r in rows if r["algo"] == algo and r["lib"] == lib), key=lambda r: r["seeds"]
            )
            if rs:
                ax.plot(
                    [r["seeds"] for r in rs], [r["env_steps_per_s"] for r in rs], "o-", label=lib
                )
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="seeds",
            ylabel="env steps / s",
            title=f"{algo.upper()} CartPole-v1",
        )
        ax.legend()
    fig.suptitle(device)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    jnp.zeros(())  # initialise the backend before timing
    main()
