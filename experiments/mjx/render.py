"""Render a rollout of an MJX env (zero or random actions) to video + PNG strip.

A quick check that rendering works on a machine (it reports which GL backend failed and
why; see :mod:`envs.mjx.render`). Trained policies are rendered by
``experiments.mjx.train``. Writes ``results/mjx_render/<env>.{mp4|gif}`` and ``_strip.png``.

    MUJOCO_GL=egl python -m experiments.mjx.render --env humanoid --steps 200     # GPU
    python -m experiments.mjx.render --env hopper --steps 20 --policy random       # CPU
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs.mjx import render
from experiments import cli


def rollout_qpos(name: str, steps: int, policy: str, seed: int) -> tuple[np.ndarray, float, str]:
    """``(qpos [steps + 1, nq], dt, xml)`` of ``steps`` steps (no reset after a fall)."""
    env, params = envs.make(name)
    shape = env.action_space(params).shape

    def run(key):
        key_reset, key_act = jax.random.split(key)
        _, state0 = env.reset(key_reset, params)

        def step(state, key):
            if policy == "random":
                action = jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)
            else:
                action = jnp.zeros(shape)
            _, state, *_ = env.step(key, state, action, params)
            return state, state.data.qpos

        _, qpos = jax.lax.scan(step, state0, jax.random.split(key_act, steps))
        return jnp.concatenate([state0.data.qpos[None], qpos])

    return np.asarray(jax.jit(run)(jax.random.key(seed))), env.dt, env.xml


def main(argv: list[str] | None = None) -> None:
    parser = cli.parser(__doc__, __spec__.name, out="results/mjx_render")
    parser.add_argument("--env", default="ant")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--policy", choices=["zero", "random"], default="random")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    args = parser.parse_args(argv)

    qpos, dt, xml = rollout_qpos(args.env, args.steps, args.policy, args.seed)
    stride = max(1, round(1 / (dt * 30)))  # about 30 frames per second of sim time
    frames = render.render_frames(xml, qpos[::stride], height=args.height, width=args.width)
    out = args.out
    video = render.save_video(frames, out / args.env, fps=1 / (dt * stride))
    strip = render.save_strip(frames, out / f"{args.env}_strip")
    print(f"{len(frames)} frames -> {video}, {strip}")


if __name__ == "__main__":
    main()
