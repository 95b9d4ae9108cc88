"""Train PPO on an MJX locomotion env over several seeds: curves, video, summary.

One command trains ``--seeds`` seeds as one ``jit(vmap(trainer))`` program with brax's
published settings (:mod:`experiments.mjx.configs`, overridable from the command line),
evaluates each seed's greedy policy on ``--eval-episodes`` episodes, renders seed 0's
greedy rollout (``mujoco.Renderer``; mp4/GIF + PNG strip, see :mod:`envs.mjx.render`) and
writes under ``--out`` (default ``results/mjx_train/<env>/``):

* ``metrics.json``: per-update metrics ``[seeds, updates]``; ``curves.png``: return vs steps;
* ``rollout.mp4`` (or ``.gif``) and ``rollout_strip.png``;
* ``summary.json``: config, compile / train seconds, env steps per second, eval returns.

    python -m experiments.mjx.train --env ant --seeds 2 --steps 10000000        # GPU
    python -m experiments.mjx.train --env hopper --seeds 2 --steps 2048 --num-envs 8 \\
        --batch-size 8 --num-minibatches 4 --unroll-length 8 --eval-episodes 2 \\
        --episode-length 20 --video-steps 10                                     # CPU smoke
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments import cli
from experiments.mjx.configs import BraxPPO, ppo_settings
from jaxrl.agents import ppo
from jaxrl.evaluate import evaluate


def add_size_args(parser: argparse.ArgumentParser) -> None:
    """Command-line overrides of the brax-style PPO sizes (defaults: the env's settings)."""
    g = parser.add_argument_group("PPO sizes (brax's names; default: experiments.mjx.configs)")
    for name in ("num_envs", "batch_size", "unroll_length", "num_minibatches"):
        g.add_argument("--" + name.replace("_", "-"), type=int, default=None)
    g.add_argument("--updates-per-batch", type=int, default=None, help="num_updates_per_batch")
    g.add_argument("--hidden", type=int, nargs="+", default=None, help="hidden_sizes")
    g.add_argument("--episode-length", type=int, default=None, help="time limit (max_steps)")


def add_precision_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--matmul-precision",
        default="highest",
        choices=["default", "high", "highest"],
        help="jax_default_matmul_precision ('highest': no TF32 on NVIDIA GPUs)",
    )


def sized(settings: BraxPPO, args: argparse.Namespace, steps: int) -> BraxPPO:
    """``settings`` with the command-line sizes and step budget applied."""
    changes: dict[str, Any] = {"num_timesteps": steps}
    for name in ("num_envs", "batch_size", "unroll_length", "num_minibatches", "episode_length"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.updates_per_batch is not None:
        changes["num_updates_per_batch"] = args.updates_per_batch
    if args.hidden is not None:
        changes["hidden_sizes"] = tuple(args.hidden)
    return dataclasses.replace(settings, **changes)


def evaluate_greedy(
    policy: Any, env: Any, params: Any, carries: Any, key: jax.Array, episodes: int
) -> jax.Array:
    """Mean greedy return per seed ``[seeds]`` of ``policy(carry, obs)`` (an agent's
    ``make_policy`` output) for a batch of trained ``carries``."""
    max_steps = int(params.max_steps)

    def one(carry, key):
        result = evaluate(lambda obs, _: policy(carry, obs), env, params, key, episodes, max_steps)
        return jnp.mean(result.returns)

    keys = jax.random.split(key, jax.tree.leaves(carries)[0].shape[0])
    return jax.jit(jax.vmap(one))(carries, keys)


def greedy_rollout(
    config: ppo.PPOConfig, env: Any, params: Any, carry: Any, key: jax.Array, steps: int
) -> tuple[np.ndarray, float, int]:
    """Seed ``carry``'s greedy episode: ``(qpos [T + 1, nq], return, length)`` (T <= steps)."""
    policy = ppo.make_policy(config, env, params)

    def run(key):
        obs0, state0 = env.reset(key, params)

        def step(loop, _):
            obs, state, done = loop
            obs, state, reward, terminated, truncated, _ = env.step(
                key, state, policy(carry, obs), params
            )
            out = (state.data.qpos, jnp.where(done, 0.0, reward), done)
            return (obs, state, done | terminated | truncated), out

        init = (obs0, state0, jnp.zeros((), bool))
        _, (qpos, rewards, was_done) = jax.lax.scan(step, init, None, length=steps)
        return state0.data.qpos, qpos, rewards, was_done

    qpos0, qpos, rewards, was_done = jax.jit(run)(key)
    length = int(np.argmax(np.asarray(was_done))) if np.any(was_done) else steps
    frames_qpos = np.concatenate([np.asarray(qpos0)[None], np.asarray(qpos)[:length]])
    return frames_qpos, float(np.sum(rewards)), length


def _plot_curves(metrics: dict[str, np.ndarray], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = metrics["env_steps"][0]
    ret = metrics["episode_return"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, r in enumerate(ret):
        ax.plot(steps, r, alpha=0.35, lw=1, label=f"seed {i}" if len(ret) <= 8 else None)
    with np.errstate(all="ignore"):
        ax.plot(steps, np.nanmean(ret, axis=0), color="k", lw=2, label="mean")
    ax.set(xlabel="env steps", ylabel="training episode return", title=title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = cli.parser(__doc__, __spec__.name, seeds=2)
    parser.add_argument("--env", default="ant", help="ant, halfcheetah, hopper, walker2d, humanoid")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--steps", type=int, default=10_000_000, help="env steps per seed")
    parser.add_argument("--eval-episodes", type=int, default=128)
    parser.add_argument("--video-steps", type=int, default=300, help="0: no video")
    add_size_args(parser)
    add_precision_arg(parser)
    args = parser.parse_args(argv)
    jax.config.update("jax_default_matmul_precision", args.matmul_precision)

    settings = sized(ppo_settings(args.env), args, args.steps)
    config = settings.ppo_config()
    env, params = envs.make(args.env, max_steps=settings.episode_length)
    out = args.out or Path("results", "mjx_train", args.env)
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"{args.env}: {config.num_updates} updates x {config.batch_size} steps, {args.seeds} seeds"
    )

    trainer = ppo.make_train(config, env, params)
    keys = jax.random.split(jax.random.key(args.seed), args.seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(trainer)).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    carries, metrics = jax.block_until_ready(compiled(keys))
    train_s = time.perf_counter() - t0
    metrics = {k: np.asarray(v) for k, v in metrics.items()}
    env_steps = int(metrics["env_steps"][0, -1]) * args.seeds
    print(f"compile {compile_s:.1f}s, train {train_s:.1f}s, {env_steps / train_s:,.0f} env steps/s")

    policy = ppo.make_policy(config, env, params)
    eval_returns = evaluate_greedy(
        policy, env, params, carries, jax.random.key(args.seed + 1), args.eval_episodes
    )
    eval_returns = np.asarray(eval_returns)
    print(f"greedy eval return per seed: {np.round(eval_returns, 1)}")

    with open(out / "metrics.json", "w") as f:
        json.dump({k: v.tolist() for k, v in metrics.items()}, f)
    _plot_curves(metrics, out / "curves.png", f"PPO on {args.env} (MJX), {args.seeds} seeds")

    video: dict[str, Any] = {}
    if args.video_steps > 0:
        carry0 = jax.tree.map(lambda x: x[0], carries)
        qpos, ret, length = greedy_rollout(
            config, env, params, carry0, jax.random.key(args.seed + 2), args.video_steps
        )
        video = {"return": ret, "length": length}
        try:
            from envs.mjx import render

            stride = max(1, round(1 / (env.dt * 30)))  # about 30 frames per second of sim time
            frames = render.render_frames(env.xml, qpos[::stride])
            fps = 1 / (env.dt * stride)
            video["video"] = str(render.save_video(frames, out / "rollout", fps=fps))
            video["strip"] = str(render.save_strip(frames, out / "rollout_strip"))
        except RuntimeError as e:
            video["error"] = str(e)
            print(f"no video: {e}")

    summary = {
        "env": args.env,
        "seeds": args.seeds,
        "device": jax.devices()[0].device_kind,
        "matmul_precision": args.matmul_precision,
        "config": dataclasses.asdict(config),
        "compile_s": compile_s,
        "train_s": train_s,
        "env_steps_per_s": env_steps / train_s,
        "final_train_return": np.nanmean(metrics["episode_return"][:, -1]).item(),
        "eval_return_mean": float(np.mean(eval_returns)),
        "eval_return_per_seed": eval_returns.tolist(),
        "rollout": video,
    }
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2, default=str)
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}, indent=2, default=str))
    return summary


if __name__ == "__main__":
    main()
