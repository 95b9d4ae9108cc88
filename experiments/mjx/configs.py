"""PPO and SAC settings for the MJX locomotion envs, starting from brax's published ones.

Each entry is a :class:`BraxPPO` / :class:`BraxSAC` in *brax's* argument names, so the same
numbers drive both ``brax.training.agents.*.train`` (``.brax_kwargs()``) and jaxrl's agents
(``.ppo_config()`` through ``PPOConfig.from_brax``, ``.sac_config()``). Sources:

* Ant / Humanoid / HalfCheetah PPO and Hopper / Walker2d SAC: brax's training notebook
  (``brax/training/learner.ipynb`` in the brax repository).
* Hopper / Walker2d PPO: not published by brax; ours, HalfCheetah's settings with
  Ant's discount (0.97) and 4096 envs (untuned).

Differences kept on purpose: brax's PPO has separate policy (4x32) and value (5x256)
networks; jaxrl's ``PPOConfig`` has one ``hidden_sizes`` for both, so both libraries get
``hidden_sizes`` (benchmarks pass it to brax's ``network_factory``). jaxrl's PPO gets
brax's policy distribution, ``policy_distribution="tanh_normal"`` (brax's
``NormalTanhDistribution``: state-dependent scale, tanh-squashed actions; not a brax
argument, so ``brax_kwargs`` drops it as it does ``hidden_sizes``). brax does not clip
gradients by default (``max_grad_norm=None``): jaxrl gets ``1e10`` (configs reject
``inf``; no gradient norm comes near it, so nothing is clipped). Neither anneals the
learning rate. ``num_timesteps`` is the published budget; scripts take a smaller one.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxrl.agents.ppo import PPOConfig
from jaxrl.agents.sac import SACConfig


@dataclasses.dataclass(frozen=True)
class BraxPPO:
    """``brax.training.agents.ppo.train`` arguments (brax's names)."""

    num_timesteps: int
    num_envs: int
    batch_size: int
    unroll_length: int
    num_minibatches: int
    num_updates_per_batch: int
    discounting: float
    learning_rate: float
    entropy_cost: float
    reward_scaling: float
    normalize_observations: bool = True
    episode_length: int = 1000
    action_repeat: int = 1
    clipping_epsilon: float = 0.3  # brax's default
    gae_lambda: float = 0.95
    hidden_sizes: tuple[int, ...] = (128, 128, 128, 128)  # policy and value (see above)
    activation: str = "swish"  # brax's default
    policy_distribution: str = "tanh_normal"  # brax's NormalTanhDistribution (jaxrl only)

    @property
    def steps_per_update(self) -> int:
        """Env steps per training step: ``batch_size * unroll_length * num_minibatches``."""
        return self.batch_size * self.unroll_length * self.num_minibatches * self.action_repeat

    def brax_kwargs(self, **overrides: Any) -> dict[str, Any]:
        """Keyword arguments for brax's PPO ``train`` (networks: pass ``network_factory``)."""
        kwargs = dataclasses.asdict(self)
        for name in ("hidden_sizes", "activation", "policy_distribution"):
            del kwargs[name]
        return {**kwargs, **overrides}

    def ppo_config(self, **overrides: Any) -> PPOConfig:
        """The same settings as a jaxrl :class:`PPOConfig` (``overrides``: its fields)."""
        if self.action_repeat != 1:
            raise ValueError("jaxrl's PPO has no action_repeat; use the env's n_frames")
        fields = dict(
            total_timesteps=self.num_timesteps,
            gamma=self.discounting,
            ent_coef=self.entropy_cost,
            clip_eps=self.clipping_epsilon,
            learning_rate=self.learning_rate,
            gae_lambda=self.gae_lambda,
            reward_scaling=self.reward_scaling,
            normalize_observations=self.normalize_observations,
            hidden_sizes=self.hidden_sizes,
            activation=self.activation,
            policy_distribution=self.policy_distribution,
            vf_coef=0.5,  # brax's vf_loss_coefficient
            max_grad_norm=1e10,  # brax: no clipping (configs reject inf)
            anneal_lr=False,
            normalize_advantages=True,
        )
        fields.update(overrides)
        return PPOConfig.from_brax(
            num_envs=self.num_envs,
            batch_size=self.batch_size,
            unroll_length=self.unroll_length,
            num_minibatches=self.num_minibatches,
            num_updates_per_batch=self.num_updates_per_batch,
            **fields,
        )


@dataclasses.dataclass(frozen=True)
class BraxSAC:
    """``brax.training.agents.sac.train`` arguments (brax's names)."""

    num_timesteps: int
    num_envs: int
    batch_size: int
    grad_updates_per_step: int
    discounting: float
    learning_rate: float
    reward_scaling: float
    normalize_observations: bool = True
    episode_length: int = 1000
    action_repeat: int = 1
    max_replay_size: int = 1_048_576
    min_replay_size: int = 8192
    tau: float = 0.005  # brax's default
    hidden_sizes: tuple[int, ...] = (256, 256)  # brax's default (relu)

    def brax_kwargs(self, **overrides: Any) -> dict[str, Any]:
        """Keyword arguments for brax's SAC ``train`` (networks: pass ``network_factory``)."""
        kwargs = dataclasses.asdict(self)
        del kwargs["hidden_sizes"]
        return {**kwargs, **overrides}

    def sac_config(self, **overrides: Any) -> SACConfig:
        """The same settings as a jaxrl :class:`SACConfig`: one vectorised env step of
        ``num_envs`` envs, then ``grad_updates_per_step`` updates, as in brax."""
        if self.action_repeat != 1:
            raise ValueError("jaxrl's SAC has no action_repeat; use the env's n_frames")
        fields = dict(
            num_envs=self.num_envs,
            total_timesteps=self.num_timesteps,
            learning_rate=self.learning_rate,
            gamma=self.discounting,
            tau=self.tau,
            batch_size=self.batch_size,
            buffer_size=self.max_replay_size,
            learning_starts=self.min_replay_size,
            train_frequency=1,
            grad_updates_per_step=self.grad_updates_per_step,
            reward_scaling=self.reward_scaling,
            normalize_observations=self.normalize_observations,
            hidden_sizes=self.hidden_sizes,
            activation="relu",
        )
        fields.update(overrides)
        return SACConfig(**fields)


PPO: dict[str, BraxPPO] = {
    "ant": BraxPPO(
        num_timesteps=50_000_000,
        num_envs=4096,
        batch_size=2048,
        unroll_length=5,
        num_minibatches=32,
        num_updates_per_batch=4,
        discounting=0.97,
        learning_rate=3e-4,
        entropy_cost=1e-2,
        reward_scaling=10.0,
    ),
    "humanoid": BraxPPO(
        num_timesteps=50_000_000,
        num_envs=2048,
        batch_size=1024,
        unroll_length=10,
        num_minibatches=32,
        num_updates_per_batch=8,
        discounting=0.97,
        learning_rate=3e-4,
        entropy_cost=1e-3,
        reward_scaling=0.1,
    ),
    "halfcheetah": BraxPPO(
        num_timesteps=50_000_000,
        num_envs=2048,
        batch_size=512,
        unroll_length=20,
        num_minibatches=32,
        num_updates_per_batch=8,
        discounting=0.95,
        learning_rate=3e-4,
        entropy_cost=1e-3,
        reward_scaling=1.0,
    ),
    # Not from brax (see the module docstring).
    "hopper": BraxPPO(
        num_timesteps=20_000_000,
        num_envs=4096,
        batch_size=1024,
        unroll_length=20,
        num_minibatches=32,
        num_updates_per_batch=8,
        discounting=0.97,
        learning_rate=3e-4,
        entropy_cost=1e-3,
        reward_scaling=1.0,
    ),
    "walker2d": BraxPPO(
        num_timesteps=20_000_000,
        num_envs=4096,
        batch_size=1024,
        unroll_length=20,
        num_minibatches=32,
        num_updates_per_batch=8,
        discounting=0.97,
        learning_rate=3e-4,
        entropy_cost=1e-3,
        reward_scaling=1.0,
    ),
}

SAC: dict[str, BraxSAC] = {
    "hopper": BraxSAC(
        num_timesteps=6_553_600,
        num_envs=128,
        batch_size=512,
        grad_updates_per_step=64,
        discounting=0.997,
        learning_rate=6e-4,
        reward_scaling=30.0,
    ),
    "walker2d": BraxSAC(
        num_timesteps=7_864_320,
        num_envs=128,
        batch_size=128,
        grad_updates_per_step=32,
        discounting=0.997,
        learning_rate=6e-4,
        reward_scaling=5.0,
    ),
}


def ppo_settings(env: str) -> BraxPPO:
    if env not in PPO:
        raise ValueError(f"No PPO settings for {env!r}; known: {', '.join(sorted(PPO))}")
    return PPO[env]


def sac_settings(env: str) -> BraxSAC:
    if env not in SAC:
        raise ValueError(f"No SAC settings for {env!r}; known: {', '.join(sorted(SAC))}")
    return SAC[env]


__all__ = ["PPO", "SAC", "BraxPPO", "BraxSAC", "ppo_settings", "sac_settings"]
