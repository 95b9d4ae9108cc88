"""Section ``pqn``: wall-clock to a greedy return of 475 on CartPole-v1, PQN vs DQN vs PPO.

Each learner trains 16 seeds as one ``vmap``-ed program with its classic-control suite config
(:mod:`experiments.classic_control.configs`; PQN: its suite entry, else ``PQNConfig()``, the paper's
CartPole settings), in 20 equal segments of updates (:meth:`jaxrl.training.Trainer.run`).
After each segment the 16 greedy policies are evaluated (32 episodes each, up to 500 steps,
:func:`jaxrl.evaluate.evaluate`) and the run stops once their mean return reaches 475.
``time_to_475_s`` counts the training segments only (compilation and evaluations excluded;
both are reported apart). Target: PQN's time below DQN's and PPO's. ``--quick``
(CPU smoke run): the three learners, 2 seeds, 2 one-update segments.
"""

from __future__ import annotations

import time

import jax
import numpy as np

import envs
from experiments.bench.common import SectionArgs, Skip, compile_timed, have, section_main, target
from jaxrl.algorithms import get_algorithm
from jaxrl.evaluate import evaluate

ENV, GOAL = "CartPole-v1", 475.0
AGENTS = ("pqn", "dqn", "ppo")
SEEDS, SEGMENTS, EVAL_EPISODES, MAX_STEPS = 16, 20, 32, 500
# quick: every learner, so that each one's GPU configuration is built and run before a GPU run
QUICK = dict(agents=AGENTS, seeds=2, segments=2, eval_episodes=2, max_steps=20)


def learner_config(agent: str, quick: bool):
    from experiments.classic_control.configs import get_entry

    try:
        return get_entry(agent, ENV).get(quick), "suite"
    except ValueError:
        return get_algorithm(agent).config_cls(), "defaults"


def time_to_goal(agent: str, quick: bool) -> dict:
    env, params = envs.make(ENV)
    alg = get_algorithm(agent)
    config, source = learner_config(agent, quick)
    trainer = alg.make_train(config, env, params)
    act = alg.make_policy(config, env, params)
    seeds = QUICK["seeds"] if quick else SEEDS
    segments = QUICK["segments"] if quick else SEGMENTS
    episodes = QUICK["eval_episodes"] if quick else EVAL_EPISODES
    max_steps = QUICK["max_steps"] if quick else MAX_STEPS
    k = 1 if quick else max(1, trainer.num_updates // segments)

    def segment(carry):
        carry, metrics = trainer.run(carry, k)
        return carry, metrics["env_steps"][-1]

    def greedy(carry, key):
        return evaluate(lambda o, _: act(carry, o), env, params, key, episodes, max_steps).returns

    keys = jax.random.split(jax.random.key(0), seeds)
    eval_keys = jax.random.split(jax.random.key(1), seeds)
    init, c0 = compile_timed(jax.vmap(trainer.init), keys)
    carry = init(keys)
    seg, c1 = compile_timed(jax.vmap(segment), carry)
    ev, c2 = compile_timed(jax.vmap(greedy), carry, eval_keys)
    train_s, eval_s, points, reached = 0.0, 0.0, [], None
    for i in range(segments):
        t0 = time.perf_counter()
        carry, steps = jax.block_until_ready(seg(carry))
        train_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        returns = np.asarray(ev(carry, eval_keys)).mean(axis=1)  # [seeds]
        eval_s += time.perf_counter() - t0
        points.append(
            {
                "updates": (i + 1) * k,
                "env_steps_per_seed": int(np.asarray(steps)[0]),
                "train_s": train_s,
                "greedy_mean": float(returns.mean()),
                "greedy_min": float(returns.min()),
            }
        )
        print(agent, points[-1], flush=True)
        if returns.mean() >= GOAL:
            reached = points[-1]
            break
    return {
        "agent": agent,
        "config_source": source,
        "config": repr(config),
        "seeds": seeds,
        "compile_s": c0 + c1 + c2,
        "eval_s": eval_s,
        "updates_per_segment": k,
        "time_to_475_s": reached["train_s"] if reached else None,
        "env_steps_to_475": reached["env_steps_per_seed"] if reached else None,
        "final_greedy_mean": points[-1]["greedy_mean"],
        "points": points,
    }


def run(args: SectionArgs) -> dict:
    if not have("jaxrl.agents.pqn"):
        raise Skip("no jaxrl.agents.pqn")
    rows = [time_to_goal(a, args.quick) for a in (QUICK["agents"] if args.quick else AGENTS)]
    t = {r["agent"]: r["time_to_475_s"] for r in rows}
    others = [t.get("dqn"), t.get("ppo")]  # None: not run (quick)
    met = None
    if t["pqn"] is not None:
        met = all(o is None or t["pqn"] < o for o in others)
    elif all(o is not None for o in others):
        met = False
    return {
        "env": ENV,
        "goal": GOAL,
        "rows": rows,
        "targets": {
            "pqn_time_to_475": target(
                "PQN wall-clock to a greedy 475 on CartPole-v1 (16 seeds, one program), "
                "below DQN's and PPO's",
                "< DQN, < PPO",
                t["pqn"],
                met,
                dqn=t.get("dqn"),
                ppo=t.get("ppo"),
            ),
        },
    }


if __name__ == "__main__":
    section_main("pqn", run)
