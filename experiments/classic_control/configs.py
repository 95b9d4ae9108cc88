"""Tuned configs of the classic-control suite: one :class:`SuiteEntry` per (agent, env) pair.

Each entry holds the full-budget config (what ``--gpu`` runs with 16 seeds), a ``quick`` one
with a small budget for CPU smoke runs (same hyperparameters, fewer env steps), the mean
greedy evaluation return the full budget is expected to reach (``target``; ``None`` where
no claim is made) and a note on where the settings come from or why a pair fails.

    from experiments.classic_control.configs import get_entry, select
    entry = get_entry("ppo", "CartPole-v1")
    entry.config.total_timesteps  # 500_000
    [e.agent for e in select(envs=["Pendulum-v1"])]  # ['ppo', 'ddpg', 'td3', 'sac']
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from jaxrl.agents.a2c import A2CConfig
from jaxrl.agents.ddpg import DDPGConfig
from jaxrl.agents.dqn import DQNConfig
from jaxrl.agents.ppo import PPOConfig
from jaxrl.agents.pqn import PQNConfig
from jaxrl.agents.reinforce import ReinforceConfig
from jaxrl.agents.sac import SACConfig
from jaxrl.agents.td3 import TD3Config

DISCRETE_ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0")
CONTINUOUS_ENVS = ("Pendulum-v1", "MountainCarContinuous-v0")
AGENTS = ("ppo", "a2c", "reinforce", "dqn", "ddpg", "td3", "sac", "pqn")


@dataclasses.dataclass(frozen=True)
class SuiteEntry:
    """One (agent, env) pair of the suite."""

    agent: str  # registry name (jaxrl.algorithms)
    env: str  # envs.make id
    config: Any  # full budget
    quick: Any  # small budget (CPU smoke runs), same hyperparameters
    target: float | None = None  # expected mean greedy eval return of the full budget
    note: str = ""

    @property
    def budget(self) -> int:
        """Env steps of the full budget (REINFORCE: an upper bound, episodes x steps)."""
        return env_steps_budget(self.config)

    def get(self, quick: bool) -> Any:
        return self.quick if quick else self.config


def env_steps_budget(config: Any) -> int:
    if isinstance(config, ReinforceConfig):
        return config.episodes * config.max_episode_steps
    return int(config.total_timesteps)


def sequential_work(config: Any) -> tuple[int, int]:
    """``(env-step iterations, gradient steps)`` one seed runs one after the other: the
    length of the program's critical path, which sets its GPU run time (seeds run in
    parallel). Env steps of all ``num_envs`` envs happen in one iteration."""
    if isinstance(config, ReinforceConfig):
        return config.num_updates * config.max_episode_steps, 2 * config.num_updates
    if isinstance(config, PPOConfig):
        sgd = config.num_minibatches * config.update_epochs
        return config.num_updates * config.rollout_length, config.num_updates * sgd
    if isinstance(config, PQNConfig):
        return config.num_updates * config.rollout_len, config.num_updates * (
            config.sgd_steps_per_update
        )
    if isinstance(config, A2CConfig):
        return config.num_updates * config.rollout_length, config.num_updates
    return (
        config.num_updates * config.train_frequency,
        config.num_updates * config.grad_updates_per_step,
    )


def _shorter(config: Any, steps: int) -> Any:
    """``config`` with a budget of about ``steps`` env steps (REINFORCE: episodes)."""
    if isinstance(config, ReinforceConfig):
        return dataclasses.replace(config, total_episodes=steps)
    kw: dict[str, Any] = {"total_timesteps": steps}
    if hasattr(config, "learning_starts"):
        kw["learning_starts"] = min(config.learning_starts, steps // 4)
    return dataclasses.replace(config, **kw)


# --------------------------------------------------------------------------- discrete

# purejaxrl / CleanRL's CartPole PPO (4 envs x 128 steps, 4 x 4 minibatch passes, annealed
# lr) with lr 1e-3 instead of 2.5e-4 (2.5e-4: one seed of two at 245 after 500k steps).
_PPO_DISCRETE = PPOConfig(
    num_envs=4,
    unroll_length=128,
    num_minibatches=4,
    update_epochs=4,
    total_timesteps=500_000,
    learning_rate=1e-3,
)

# The agent's defaults (16 envs x 8 steps, one step per update) with lr 3e-3.
_A2C_DISCRETE = A2CConfig(
    num_envs=16,
    unroll_length=8,
    total_timesteps=500_000,
    learning_rate=3e-3,
)

# Sutton & Barto's REINFORCE with a learned baseline, 16 whole episodes per update (lr
# 3e-3; 4 CPU seeds: 500, 500, 500, 499 after 4800 episodes, one of 2 at 376 after 3200).
_REINFORCE_CARTPOLE = ReinforceConfig(
    num_envs=16,
    max_episode_steps=500,
    total_episodes=4800,
    learning_rate=3e-3,
    value_learning_rate=1e-3,
    baseline=True,
)
# Acrobot's -1 per step gives every timed-out episode the same returns, so the gradient
# vanishes while no episode reaches the goal: an entropy bonus keeps exploring, normalised
# advantages and no gamma^t weighting keep the late steps' gradient (with the CartPole
# settings one seed of two stayed at -500).
_REINFORCE_ACROBOT = dataclasses.replace(
    _REINFORCE_CARTPOLE,
    total_episodes=3200,
    ent_coef=0.01,
    normalize_advantages=True,
    discount_weighting=False,
)

# rl-baselines3-zoo's CartPole DQN made batch-friendly (4 envs x 64 steps, then 128 SGD
# steps; jaxrl's off-policy helper's version), made steadier for the final greedy policy:
# double-DQN targets, a soft target update (tau 0.02) every SGD step, lr 1e-3 instead of
# 2.3e-3, a buffer that keeps every transition, 300k steps. Judged on 16 seeds and every 4
# consecutive ones (experiments.bench.suite_robustness, benchmarks/cpu): lr 1e-3: mean 497.5,
# worst 4 490 (seeds 16-31: 482, worst 4 433); lr 5e-4 (the earlier setting, picked on 4
# seeds): mean 480, worst 4 437 (H100: 445 and 348; the earlier random stream, seeds 16-31:
# 420 and 371), and which seeds fail moves with float rounding (XLA flags, seeds per program,
# device); lr 2.5e-4 with tau 0.01 and clipping at 10: mean 363 (too slow for the budget).
_DQN_CARTPOLE = DQNConfig(
    num_envs=4,
    total_timesteps=300_000,
    learning_rate=1e-3,
    batch_size=64,
    buffer_size=300_000,
    learning_starts=1_000,
    train_frequency=64,
    grad_updates_per_step=128,
    target_update_period=1,
    tau=0.02,
    double_dqn=True,
    exploration_fraction=0.1,
    end_e=0.04,
    hidden_sizes=(64, 64),
)
# rl-baselines3-zoo's Acrobot DQN (one SGD step per env step, target copy every 250),
# 4 envs x 16 steps per update, (64, 64) instead of (256, 256), final epsilon 0.05 and 200k
# steps (at 100k steps with epsilon 0.1 one greedy policy of two looped at -500).
_DQN_ACROBOT = DQNConfig(
    num_envs=4,
    total_timesteps=200_000,
    learning_rate=6.3e-4,
    batch_size=128,
    buffer_size=50_000,
    learning_starts=1_000,
    train_frequency=16,
    grad_updates_per_step=64,
    target_update_period=250,
    exploration_fraction=0.12,
    end_e=0.05,
    hidden_sizes=(64, 64),
)
# rl-baselines3-zoo's MountainCar DQN (16 env steps then 8 SGD steps, gamma 0.98, target
# copy every 600 env steps), (64, 64) instead of (256, 256).
_DQN_MOUNTAINCAR = DQNConfig(
    total_timesteps=300_000,
    learning_rate=4e-3,
    gamma=0.98,
    batch_size=128,
    buffer_size=10_000,
    learning_starts=1_000,
    train_frequency=16,
    grad_updates_per_step=8,
    target_update_period=300,
    exploration_fraction=0.2,
    end_e=0.07,
    hidden_sizes=(64, 64),
)

# PQN (Gallici et al. 2024). CartPole: 16 envs x 32 steps, 4 epochs x 4 minibatches, 2 x 64
# LayerNorm MLP, RAdam 1.5e-3 annealed, rewards x 0.1, lambda 0.95, epsilon 1 -> 0.05 over
# the first 10%, 300k steps (CPU tuning, 8 seeds: 500 x 8; lr 3e-3: one seed of 8 at 198
# after 300k, one at 316 after 200k). purejaxql's settings (PQNConfig's defaults: 32 x 64
# steps, 2 x 256, lr 1e-4) gave 500, 500, 500, 135 after 500k steps.
_PQN_CARTPOLE = PQNConfig(
    num_envs=16,
    rollout_len=32,
    num_minibatches=4,
    update_epochs=4,
    total_timesteps=300_000,
    hidden_sizes=(64, 64),
    learning_rate=1.5e-3,
    exploration_fraction=0.1,
)
# rejax's gymnax PQN settings for Acrobot and MountainCar (16 envs x 128 steps, 5 epochs x 16
# minibatches, 2 x 64 LayerNorm MLP, constant Adam 3e-4, lambda 0.9, epsilon over half the
# run) with rewards x 0.1 (MountainCar CPU tuning, 4 seeds: mean -118, min -137; epsilon over
# 30%: -138, min -172; lr 1e-3: one seed of 4 at -200).
_PQN_SMALL = PQNConfig(
    num_envs=16,
    rollout_len=128,
    num_minibatches=16,
    update_epochs=5,
    total_timesteps=500_000,
    hidden_sizes=(64, 64),
    optimizer="adam",
    anneal_lr=False,
    learning_rate=3e-4,
    q_lambda=0.9,
    reward_scaling=0.1,
    exploration_fraction=0.5,
)
_PQN_ACROBOT = _PQN_SMALL
_PQN_MOUNTAINCAR = _PQN_SMALL

# --------------------------------------------------------------------------- continuous

# 16 envs x 128 steps, 8 minibatches x 10 epochs, observation normalisation; Pendulum adds
# gamma 0.95 and reward scaling 0.1 (rewards down to -16 per step).
_PPO_PENDULUM = PPOConfig(
    num_envs=16,
    unroll_length=128,
    num_minibatches=8,
    update_epochs=10,
    total_timesteps=500_000,
    learning_rate=1e-3,
    gamma=0.95,
    ent_coef=0.0,
    normalize_observations=True,
    reward_scaling=0.1,
)
_PPO_MCC = PPOConfig(
    num_envs=16,
    unroll_length=128,
    num_minibatches=8,
    update_epochs=10,
    total_timesteps=500_000,
    learning_rate=3e-4,
    ent_coef=0.0,
    normalize_observations=True,
)
# (128, 128) networks, batch 128, lr 1e-3 for actor and critics (jaxrl's off-policy helper).
_OFF_PENDULUM = dict(
    total_timesteps=30_000,
    learning_starts=1_000,
    learning_rate=1e-3,
    batch_size=128,
    hidden_sizes=(128, 128),
)
_OFF_MCC = dict(
    total_timesteps=50_000,
    learning_starts=5_000,
    learning_rate=1e-3,
    batch_size=128,
    hidden_sizes=(64, 64),
)

_MCC_NOTE = (
    "MountainCarContinuous is an exploration problem: the goal (+100) must be found before "
    "the action cost teaches the agent to stand still (return ~0). "
)
_MCC_NOTES = {
    "ppo": _MCC_NOTE + "PPO's initial std-1 Gaussian finds it: 4 of 4 CPU runs at 93.6.",
    "ddpg": _MCC_NOTE + "DDPG with noise std 1.0: 1 of 2 CPU runs solved (93.4), 1 at 0.",
    "td3": _MCC_NOTE + "TD3 with noise std 1.0: 1 of 2 runs in tuning, 0 of 2 in the suite.",
    "sac": _MCC_NOTE + "SAC (autotuned entropy): 0 of 6 CPU runs ever reached the goal.",
}


def _entries() -> tuple[SuiteEntry, ...]:
    e = []
    for env, target in (("CartPole-v1", 475.0), ("Acrobot-v1", -100.0)):
        e.append(SuiteEntry("ppo", env, _PPO_DISCRETE, _shorter(_PPO_DISCRETE, 100_000), target))
    for env, target in (("CartPole-v1", 450.0), ("Acrobot-v1", -100.0)):
        e.append(SuiteEntry("a2c", env, _A2C_DISCRETE, _shorter(_A2C_DISCRETE, 100_000), target))
    for env, config, target in (
        ("CartPole-v1", _REINFORCE_CARTPOLE, 450.0),
        ("Acrobot-v1", _REINFORCE_ACROBOT, -100.0),
    ):
        e.append(SuiteEntry("reinforce", env, config, _shorter(config, 640), target))
    for env, config, target in (
        ("CartPole-v1", _DQN_CARTPOLE, 450.0),
        ("Acrobot-v1", _DQN_ACROBOT, -100.0),
        ("MountainCar-v0", _DQN_MOUNTAINCAR, -160.0),
    ):
        e.append(SuiteEntry("dqn", env, config, _shorter(config, 30_000), target))
    for env, config, target in (
        ("CartPole-v1", _PQN_CARTPOLE, 475.0),
        ("Acrobot-v1", _PQN_ACROBOT, -100.0),
        ("MountainCar-v0", _PQN_MOUNTAINCAR, -160.0),
    ):
        e.append(SuiteEntry("pqn", env, config, _shorter(config, 65_536), target))
    e.append(
        SuiteEntry("ppo", "Pendulum-v1", _PPO_PENDULUM, _shorter(_PPO_PENDULUM, 100_000), -250.0)
    )
    e.append(
        SuiteEntry(
            "ppo",
            "MountainCarContinuous-v0",
            _PPO_MCC,
            _shorter(_PPO_MCC, 100_000),
            90.0,  # Gymnasium's "solved"
            _MCC_NOTES["ppo"],
        )
    )
    for cls, name in ((DDPGConfig, "ddpg"), (TD3Config, "td3"), (SACConfig, "sac")):
        pend = cls(**_OFF_PENDULUM)
        e.append(SuiteEntry(name, "Pendulum-v1", pend, _shorter(pend, 5_000), -200.0))
        # Deterministic actors explore only through their Gaussian noise: std 1.0 (0.3
        # never found the goal in 50k steps on 2 seeds).
        noise = {} if cls is SACConfig else {"exploration_noise": 1.0}
        mcc = cls(**_OFF_MCC, **noise)
        e.append(
            SuiteEntry(
                name,
                "MountainCarContinuous-v0",
                mcc,
                _shorter(mcc, 10_000),
                None,
                _MCC_NOTES[name],
            )
        )
    return tuple(e)


SUITE: dict[tuple[str, str], SuiteEntry] = {(x.agent, x.env): x for x in _entries()}


def get_entry(agent: str, env: str) -> SuiteEntry:
    """The suite entry of ``(agent, env)``; ``ValueError`` for a pair outside the suite."""
    if (agent, env) not in SUITE:
        have = ", ".join(e for a, e in SUITE if a == agent) or "none"
        raise ValueError(f"({agent!r}, {env!r}) is not a suite pair; {agent!r} runs on: {have}")
    return SUITE[(agent, env)]


def select(
    agents: Sequence[str] | None = None, envs: Sequence[str] | None = None
) -> list[SuiteEntry]:
    """The suite pairs with an agent in ``agents`` and an env in ``envs`` (``None``: all), in
    suite order; unknown names raise ``ValueError``."""
    for name in agents or ():
        if name not in AGENTS:
            raise ValueError(f"Unknown agent {name!r}; suite agents: {', '.join(AGENTS)}")
    for name in envs or ():
        if name not in DISCRETE_ENVS + CONTINUOUS_ENVS:
            known = ", ".join(DISCRETE_ENVS + CONTINUOUS_ENVS)
            raise ValueError(f"Unknown env {name!r}; suite envs: {known}")
    chosen = [
        x
        for x in SUITE.values()
        if (agents is None or x.agent in agents) and (envs is None or x.env in envs)
    ]
    if not chosen:
        raise ValueError(f"No suite pair has an agent in {agents} and an env in {envs}")
    return chosen


__all__ = [
    "AGENTS",
    "CONTINUOUS_ENVS",
    "DISCRETE_ENVS",
    "SUITE",
    "SuiteEntry",
    "env_steps_budget",
    "get_entry",
    "select",
    "sequential_work",
]
