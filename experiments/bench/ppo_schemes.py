"""Why jaxrl's PPO returned less than rejax's at rejax's CartPole settings: a study.

Trains ``--seeds`` seeds (one program per variant) of jaxrl's PPO at rejax's settings
(:func:`experiments.bench.vs_rejax.ppo_config`, 500k steps), and rejax's PPO, and evaluates
every final policy with the same evaluator (``jaxrl.evaluate`` on jaxrl's CartPole-v1, 128
episodes, greedy and sampled). Variants, each changing one thing that differs from rejax:

* ``default``: one Adam (eps 1e-5) over the joint loss under one global-norm clip,
  orthogonal initialisation (hidden gain sqrt 2, policy head 0.01, value head 1), no value
  clipping;
* ``clip_value_loss=True``: the ``PPOConfig`` option (rejax's and CleanRL's value clipping);
* ``lecun_hidden`` (study only, no option): the hidden (torso) layers initialised with flax's
  default (LeCun normal, rejax's) instead, by swapping ``jaxrl.nets``' initialiser while the
  program is built (heads: orthogonal 0.01 / 1 as before); ``lecun_init`` (not run by
  default): every layer so;
* ``per_network_clip`` (study only): the gradient clipped on each network's own global norm
  (as separate actor and critic optimisers would), by swapping PPO's optimiser builder.

Writes ``<out>/ppo_schemes.json``; not part of the GPU report (a CPU runs it in a few minutes
per variant at 8 seeds).

    python -m experiments.bench.ppo_schemes --out benchmarks/cpu --seeds 8
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator

import flax.linen as nn
import jax
import numpy as np
import optax

from experiments import cli
from experiments.bench.common import have, with_meta, write_json
from experiments.bench.vs_rejax import EVAL_EPISODES, STEPS, ours, peer


@contextlib.contextmanager
def swapped(module, name: str, value) -> Iterator[None]:
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def lecun_init() -> contextlib.AbstractContextManager:
    """LeCun normal in every layer: the torso's (``jaxrl.nets.layers``) and the heads'
    (``jaxrl.nets.heads``), which look ``orthogonal`` up when a network is built."""
    from jaxrl.nets import heads, layers

    stack = contextlib.ExitStack()
    for module in (layers, heads):
        stack.enter_context(
            swapped(module, "orthogonal", lambda scale=1.0: nn.initializers.lecun_normal())
        )
    return stack


def lecun_hidden() -> contextlib.AbstractContextManager:
    """LeCun normal in the hidden (torso) layers only; the heads keep their orthogonal init."""
    from jaxrl.nets import layers

    return swapped(layers, "orthogonal", lambda scale=1.0: nn.initializers.lecun_normal())


def per_network_clip() -> contextlib.AbstractContextManager:
    """PPO's optimiser (global-norm clip + Adam) applied to each network on its own."""
    from jaxrl.agents.on_policy import actor_critic

    build = actor_critic.actor_critic_optimizer

    def labels(params):
        def label(path, _):
            return "value" if "'value'" in jax.tree_util.keystr(path) else "policy"

        return jax.tree_util.tree_map_with_path(label, params)

    def optimizer(config, steps_per_update):
        one = build(config, steps_per_update)
        return optax.multi_transform({"policy": one, "value": one}, labels)

    return swapped(actor_critic, "actor_critic_optimizer", optimizer)


VARIANTS: dict[str, tuple[dict, Callable[[], contextlib.AbstractContextManager]]] = {
    "default": ({}, contextlib.nullcontext),
    "clip_value_loss=True": ({"clip_value_loss": True}, contextlib.nullcontext),
    "lecun_init": ({}, lecun_init),
    "lecun_hidden": ({}, lecun_hidden),
    "per_network_clip": ({}, per_network_clip),
}


DEFAULT_VARIANTS = ("default", "clip_value_loss=True", "lecun_hidden", "per_network_clip")


def evaluate_variant(fn, seeds: int, context) -> dict:
    keys = jax.random.split(jax.random.key(1), seeds)
    t0 = time.perf_counter()
    with context():
        compiled = jax.jit(jax.vmap(fn)).lower(keys).compile()
    out = jax.block_until_ready(compiled(keys))
    row = {"seeds": seeds, "wall_s": time.perf_counter() - t0}
    for k, v in out.items():
        v = np.asarray(v, np.float64)
        row[f"{k}_mean"] = float(v.mean())
        row[f"{k}_stderr"] = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else None
        row[f"{k}_min"] = float(v.min())
        row[k] = v.round(1).tolist()
    return row


def main(argv: list[str] | None = None) -> dict:
    p = cli.parser(__doc__, __spec__.name, out=cli.REQUIRED, seeds=8)
    p.add_argument("--steps", type=int, default=STEPS["ppo"])
    p.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    p.add_argument("--variants", default=",".join(DEFAULT_VARIANTS), help=f"of {list(VARIANTS)}")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    for name in args.variants.split(","):
        overrides, context = VARIANTS[name]
        with context():  # the network and optimiser are built inside ``ours``
            fn = ours("ppo", args.steps, args.episodes, **overrides)
        rows.append({"lib": "jaxrl", "variant": name, **evaluate_variant(fn, args.seeds, context)})
        print(name, rows[-1]["greedy_mean"], flush=True)
    if have("rejax"):
        row = evaluate_variant(
            peer("ppo", args.steps, args.episodes), args.seeds, contextlib.nullcontext
        )
        rows.append({"lib": "rejax", "variant": "rejax", **row})
    result = with_meta(
        "ppo_schemes",
        False,
        time.perf_counter() - t0,
        {"steps": args.steps, "eval_episodes": args.episodes, "rows": rows},
        argv,
    )
    write_json(args.out / "ppo_schemes.json", result)
    return result


if __name__ == "__main__":
    main()
