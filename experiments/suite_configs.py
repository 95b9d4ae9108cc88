"""Tuned configs of the classic-control suite: one :class:`SuiteEntry` per (agent, env) pair.

Each entry holds the full-budget config (what ``--gpu`` runs with 16 seeds), a ``quick`` one
with a small budget for CPU smoke runs (same hyperparameters, fewer env steps), the mean
greedy evaluation return the full budget is expected to reach (``target``; ``None`` where
no claim is made) and a note on where the settings come from or why a pair fails.

    from experiments.suite_configs import get_entry, select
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
from jaxrl.agents.reinforce import ReinforceConfig
from jaxrl.agents.sac import SACConfig
from jaxrl.agents.td3 import TD3Config

DISCRETE_ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0")
CONTINUOUS_ENVS = ("Pendulum-v1", "MountainCarContinuous-v0")
AGENTS = ("ppo", "a2c", "reinforce", "dqn", "ddpg", "td3", "sac")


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
        return config.total_episodes * config.max_episode_steps
    return int(config.total_timesteps)


def _shorter(config: Any, steps: int) -> Any:
    """``config`` with a budget of about ``steps`` env steps (REINFORCE: episodes)."""
    if isinstance(config, ReinforceConfig):
        return dataclasses.replace(config, total_episodes=steps)
    kw: dict[str, Any] = {"total_timesteps": steps}
    if hasattr(config, "learning_starts"):
        kw["learning_starts"] = min(config.learning_starts, steps // 4)
    if hasattr(config, "exploration_fraction"):
        kw["exploration_fraction"] = config.exploration_fraction
    return dataclasses.replace(config, **kw)


# --------------------------------------------------------------------------- discrete

# purejaxrl / CleanRL's CartPole PPO (4 envs x 128 steps, 4 x 4 minibatch passes, annealed
# lr). Acrobot and MountainCar use the same settings.
_PPO_DISCRETE = PPOConfig(
    num_envs=4,
    unroll_length=128,
    num_minibatches=4,
    update_epochs=4,
    total_timesteps=500_000,
    learning_rate=2.5e-4,
)

_A2C_DISCRETE = A2CConfig(
    num_envs=16,
    unroll_length=8,
    total_timesteps=500_000,
    learning_rate=1e-3,
)

_REINFORCE = ReinforceConfig(
    num_envs=16,
    max_episode_steps=500,
    total_episodes=3200,
    learning_rate=1e-3,
    value_learning_rate=1e-3,
    baseline=True,
)

_DQN_CARTPOLE = DQNConfig(total_timesteps=500_000)
_DQN_ACROBOT = DQNConfig(total_timesteps=500_000)
_DQN_MOUNTAINCAR = DQNConfig(total_timesteps=500_000)

# --------------------------------------------------------------------------- continuous

_PPO_PENDULUM = PPOConfig(
    num_envs=16,
    unroll_length=128,
    num_minibatches=8,
    update_epochs=10,
    total_timesteps=1_000_000,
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
    total_timesteps=1_000_000,
    learning_rate=3e-4,
    gamma=0.99,
    ent_coef=0.0,
    normalize_observations=True,
)
_OFF_PENDULUM = dict(total_timesteps=20_000, learning_starts=1_000, learning_rate=1e-3)
_OFF_MCC = dict(total_timesteps=100_000, learning_starts=10_000, learning_rate=3e-4)


def _entries() -> tuple[SuiteEntry, ...]:
    e = []
    for env in ("CartPole-v1", "Acrobot-v1"):
        e.append(SuiteEntry("ppo", env, _PPO_DISCRETE, _shorter(_PPO_DISCRETE, 100_000)))
        e.append(SuiteEntry("a2c", env, _A2C_DISCRETE, _shorter(_A2C_DISCRETE, 100_000)))
        e.append(SuiteEntry("reinforce", env, _REINFORCE, _shorter(_REINFORCE, 640)))
    e.append(SuiteEntry("dqn", "CartPole-v1", _DQN_CARTPOLE, _shorter(_DQN_CARTPOLE, 100_000)))
    e.append(SuiteEntry("dqn", "Acrobot-v1", _DQN_ACROBOT, _shorter(_DQN_ACROBOT, 100_000)))
    e.append(
        SuiteEntry("dqn", "MountainCar-v0", _DQN_MOUNTAINCAR, _shorter(_DQN_MOUNTAINCAR, 100_000))
    )
    e.append(SuiteEntry("ppo", "Pendulum-v1", _PPO_PENDULUM, _shorter(_PPO_PENDULUM, 100_000)))
    e.append(SuiteEntry("ppo", "MountainCarContinuous-v0", _PPO_MCC, _shorter(_PPO_MCC, 100_000)))
    for cls, name in ((DDPGConfig, "ddpg"), (TD3Config, "td3"), (SACConfig, "sac")):
        pend = cls(**_OFF_PENDULUM)
        e.append(SuiteEntry(name, "Pendulum-v1", pend, _shorter(pend, 5_000)))
        mcc = cls(**_OFF_MCC)
        e.append(SuiteEntry(name, "MountainCarContinuous-v0", mcc, _shorter(mcc, 20_000)))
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
]
