"""Proximal Policy Optimization (Schulman et al. 2017) with GAE, as a pure :class:`Trainer`.

One update = collect ``num_unrolls * unroll_length`` steps in each of ``num_envs`` envs,
compute GAE advantages over that whole sequence (bootstrapping truncated steps from
``V(final_obs)``, never terminated ones), then ``update_epochs`` passes of
``num_minibatches`` shuffled minibatches of the clipped surrogate + value loss - entropy
bonus, with per-minibatch advantage normalisation, global-norm gradient clipping and Adam
(optionally with a linearly annealed learning rate). Discrete action spaces get a
categorical policy. 1-D ``Box`` ones get, with ``policy_distribution="gaussian"`` (default),
a Gaussian with state-independent log-std whose samples are clipped to the bounds when
stepping the env, or with ``"tanh_normal"`` brax PPO's policy: a Normal with a
state-dependent scale ``softplus(.) + 0.001`` whose pre-tanh sample ``u`` is learned from
(``log_prob`` with the tanh correction, entropy estimated at one sample per minibatch) while
the env gets ``tanh(u)`` in ``(-1, 1)``, then clipped to the bounds.

Data parallelism: with ``pmean_axis="d"`` the trainer expects to run under a
``vmap``/``shard_map`` axis ``"d"`` in which every replica gets the *same* key and steps its
own ``num_envs`` envs (``num_envs`` and ``total_timesteps`` are per replica); gradients,
advantage statistics and observation statistics are averaged over the axis, so all
replicas hold identical parameters. ``env_steps`` then counts every replica's steps.

The loop is :mod:`jaxrl.agents.on_policy` (:func:`~jaxrl.agents.on_policy.actor_critic_agent`,
shared with A2C); this module holds the config and the update rule. The carry is an
:class:`~jaxrl.agents.on_policy.OnPolicyState`; trained parameters are ``carry.params``
(with ``carry.obs_stats`` when observations are normalised).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from envs.core import Environment
from jaxrl.agents import on_policy
from jaxrl.algorithms import Act
from jaxrl.config import check_divisible, check_positive_int, check_range, document_fields
from jaxrl.losses import ppo_clip_loss
from jaxrl.training import Metrics, Trainer

# brax.training.agents.ppo.train argument names -> PPOConfig fields.
_BRAX_ALIASES = {
    "num_timesteps": "total_timesteps",
    "discounting": "gamma",
    "entropy_cost": "ent_coef",
    "clipping_epsilon": "clip_eps",
}


@document_fields
@dataclasses.dataclass(frozen=True)
class PPOConfig(on_policy.ActorCriticConfig):
    """PPO hyperparameters: the fields of :class:`~jaxrl.agents.on_policy.ActorCriticConfig`
    (with PPO's defaults of the first six below), then PPO's own. Defaults: purejaxrl's
    CartPole settings, except ``learning_rate`` 1e-3 (purejaxrl: 2.5e-4). On CartPole-v1 after
    499,712 steps their greedy return is 500 on 15 of 16 seeds and 354 on the other
    (``benchmarks/nvidia-h100-80gb-hbm3/suite.json``, an NVIDIA H100).
    """

    num_envs: int = 4
    unroll_length: int = 128  # steps per env per unroll
    total_timesteps: int = 500_000  # per replica when pmean_axis is set
    learning_rate: float = 1e-3
    anneal_lr: bool = True  # linear decay to 0 over the run
    normalize_advantages: bool = True  # per minibatch
    num_unrolls: int = 1  # sequential unrolls per update (brax's batch arithmetic)
    num_minibatches: int = 4
    update_epochs: int = 4
    clip_eps: float = 0.2
    clip_value_loss: bool = False  # clip V to clip_eps around the rollout's V (CleanRL clip_vloss)
    policy_distribution: str = "gaussian"  # Box actions: "gaussian" or "tanh_normal" (brax's)

    def __post_init__(self):
        super().__post_init__()
        for name in ("num_unrolls", "num_minibatches", "update_epochs"):
            check_positive_int(name, getattr(self, name))
        check_divisible(
            "num_envs * unroll_length * num_unrolls / num_minibatches",
            self.batch_size,
            self.num_minibatches,
            "transitions per update (num_envs * unroll_length * num_unrolls)",
        )
        on_policy.check_policy_distribution(self)
        check_range("clip_eps", self.clip_eps, 0.0, low_open=True)
        if not isinstance(self.clip_value_loss, bool):
            raise ValueError(f"clip_value_loss must be a bool, got {self.clip_value_loss!r}")
        self.check_budget("num_envs * unroll_length * num_unrolls")

    @property
    def rollout_length(self) -> int:
        """Steps per env per update."""
        return self.unroll_length * self.num_unrolls

    @classmethod
    def from_brax(
        cls,
        num_envs: int,
        batch_size: int,
        unroll_length: int,
        num_minibatches: int,
        num_updates_per_batch: int,
        **rest: Any,
    ) -> PPOConfig:
        """A config from brax's PPO arguments.

        brax collects ``batch_size * num_minibatches`` unrolls of ``unroll_length`` per
        update (``batch_size * unroll_length * num_minibatches`` env steps), i.e.
        ``num_unrolls = batch_size * num_minibatches / num_envs`` sequential unrolls;
        ``num_updates_per_batch`` is ``update_epochs``. ``rest`` takes PPOConfig fields or
        brax's names (``num_timesteps``, ``discounting``, ``entropy_cost``,
        ``clipping_epsilon``). Unlike brax, GAE runs over all unrolls of an env at once and
        minibatches are shuffled transitions (same sizes).
        """
        for name, value in (("num_envs", num_envs), ("batch_size", batch_size)):
            check_positive_int(name, value)
        check_positive_int("num_minibatches", num_minibatches)
        check_divisible(
            "batch_size * num_minibatches / num_envs",
            batch_size * num_minibatches,
            num_envs,
            "brax's unrolls per update (batch_size * num_minibatches)",
        )
        kwargs = {}
        for name, value in rest.items():
            field = _BRAX_ALIASES.get(name, name)
            if field in kwargs:
                raise ValueError(f"{field} given twice (as {name!r} and its alias)")
            kwargs[field] = value
        return cls(
            num_envs=num_envs,
            unroll_length=unroll_length,
            num_unrolls=batch_size * num_minibatches // num_envs,
            num_minibatches=num_minibatches,
            update_epochs=num_updates_per_batch,
            **kwargs,
        )


def clipped_value_loss(
    value: jax.Array, old_value: jax.Array, target: jax.Array, clip_eps: float | jax.Array
) -> jax.Array:
    """PPO's clipped value loss (OpenAI baselines; CleanRL's ``clip_vloss``), all ``[B]``:
    ``0.5 mean(max((V - G)^2, (V_old + clip(V - V_old, -eps, eps) - G)^2))``."""
    target = jax.lax.stop_gradient(target)
    clipped = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
    return 0.5 * jnp.mean(jnp.maximum((value - target) ** 2, (clipped - target) ** 2))


def ppo_policy_term(
    log_prob: jax.Array, advantage: jax.Array, batch: on_policy.Batch, config: PPOConfig
) -> tuple[jax.Array, Metrics]:
    """The clipped surrogate of the probability ratio (Schulman et al. 2017, eq. 7)."""
    return ppo_clip_loss(log_prob, batch.log_prob, advantage, config.clip_eps)


def ppo_value_term(value: jax.Array, batch: on_policy.Batch, config: PPOConfig) -> jax.Array:
    """:func:`clipped_value_loss` with ``clip_value_loss``, else the squared error."""
    if config.clip_value_loss:
        return clipped_value_loss(value, batch.value, batch.target, config.clip_eps)
    return on_policy.squared_value_term(value, batch, config)


def ppo_loss(
    params: Any,
    network: Any,
    batch: on_policy.Batch,
    config: PPOConfig,
    key: jax.Array | None = None,
) -> tuple[jax.Array, Metrics]:
    """Clipped surrogate + ``vf_coef`` * value loss - ``ent_coef`` * entropy, on a minibatch
    (``key``: the entropy estimate's sample, ``policy_distribution="tanh_normal"`` only)."""
    return on_policy.actor_critic_loss(
        ppo_policy_term, ppo_value_term, params, network, batch, config, key
    )


# PPO's update rule, (key, params, opt_state, batch, network, optimizer, config) ->
# (params, opt_state, metrics): ``update_epochs`` shuffled passes of ``num_minibatches``
# gradient steps of ppo_loss each (gradients averaged over ``pmean_axis``).
ppo_update = on_policy.sgd_rule(ppo_loss)


def ppo_agent(config: PPOConfig, env: Environment, env_params: Any) -> on_policy.OnPolicyAgent:
    """PPO's :class:`~jaxrl.agents.on_policy.OnPolicyAgent`."""
    return on_policy.actor_critic_agent(config, env, env_params, "PPO", ppo_update)


def make_train(config: PPOConfig, env: Environment, env_params: Any = None) -> Trainer:
    """PPO on the base env ``env`` (wrapped here with AutoReset/EpisodeStatistics/VecEnv):
    :func:`~jaxrl.agents.on_policy.make_on_policy_train` of :func:`ppo_agent`."""
    return on_policy.make_on_policy_train(ppo_agent, config, env, env_params)


def make_policy(config: PPOConfig, env: Environment, env_params: Any = None) -> Act:
    """``act(carry_or_params, obs, key=None) -> action`` of PPO: greedy when ``key`` is None,
    else a sample. Params: ``Trainer.params(carry)`` = ``carry.params``."""
    return on_policy.make_on_policy_policy(ppo_agent, config, env, env_params)


__all__ = [
    "PPOConfig",
    "clipped_value_loss",
    "make_policy",
    "make_train",
    "ppo_agent",
    "ppo_loss",
    "ppo_policy_term",
    "ppo_update",
    "ppo_value_term",
]
