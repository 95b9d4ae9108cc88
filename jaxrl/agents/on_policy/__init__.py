"""The pieces every on-policy agent (REINFORCE, A2C, PPO, PQN) is built from.

* :mod:`.rollout`: vectorised envs and :func:`rollout`, a policy run for ``T`` steps in ``N``
  envs giving a :class:`Trajectory` ``[T, N]`` (``terminated`` / ``truncated`` apart,
  ``final_obs`` before the auto-reset);
* :mod:`.targets`: advantages and returns of a trajectory per env (GAE, lambda-returns,
  Monte-Carlo returns), ``[T, N]``;
* :mod:`.sgd`: one :func:`gradient_step`, and :func:`sgd_epochs` of shuffled minibatches;
* :mod:`.config`: the configs' derived sizes (:class:`RolloutBudget`) and shared checks;
* :mod:`.parallel`: data-parallel helpers (``pmean``/``psum`` over a named axis);
* :mod:`.loop`: the plug-in, :class:`OnPolicyAgent`, and the one rollout-and-learn loop
  (:func:`make_on_policy_train`) and evaluation policy (:func:`make_on_policy_policy`), and
  :func:`on_policy_learner`, the ``make_train`` / ``make_policy`` of a learner module;
* :mod:`.actor_critic`: the agent of A2C and PPO (GAE on separate policy/value networks),
  parametrised by the learner's update rule.
"""

from jaxrl.agents.on_policy.actor_critic import (
    ActorCriticConfig,
    ActorCriticState,
    Batch,
    Loss,
    PolicyTerm,
    UpdateRule,
    ValueTerm,
    actor_critic_agent,
    actor_critic_loss,
    actor_critic_optimizer,
    build_actor_critic,
    check_actor_critic_config,
    gae_batch,
    sgd_rule,
    squared_value_term,
)
from jaxrl.agents.on_policy.config import (
    RolloutBudget,
    check_common_fields,
    check_init_log_std,
    check_policy_distribution,
    check_policy_env,
    policy_distribution,
)
from jaxrl.agents.on_policy.loop import (
    OnPolicyAgent,
    OnPolicyState,
    init_on_policy_state,
    learn_from_batch,
    make_on_policy_policy,
    make_on_policy_train,
    on_policy_learner,
    state_params,
)
from jaxrl.agents.on_policy.parallel import pmean, psum, replica_key, update_obs_stats
from jaxrl.agents.on_policy.rollout import (
    ActFn,
    Trajectory,
    check_spaces,
    episode_return_mean,
    flatten_steps,
    make_vec_env,
    reset,
    rollout,
)
from jaxrl.agents.on_policy.sgd import LossFn, gradient_step, sgd_epochs
from jaxrl.agents.on_policy.targets import (
    first_episode_mask,
    gae,
    lambda_targets,
    monte_carlo_returns,
    over_envs,
)

__all__ = [
    "ActFn",
    "ActorCriticConfig",
    "ActorCriticState",
    "Batch",
    "Loss",
    "LossFn",
    "OnPolicyAgent",
    "OnPolicyState",
    "PolicyTerm",
    "RolloutBudget",
    "Trajectory",
    "UpdateRule",
    "ValueTerm",
    "actor_critic_agent",
    "actor_critic_loss",
    "actor_critic_optimizer",
    "build_actor_critic",
    "check_actor_critic_config",
    "check_common_fields",
    "check_init_log_std",
    "check_policy_distribution",
    "check_policy_env",
    "check_spaces",
    "episode_return_mean",
    "first_episode_mask",
    "flatten_steps",
    "gae",
    "gae_batch",
    "gradient_step",
    "init_on_policy_state",
    "learn_from_batch",
    "lambda_targets",
    "make_on_policy_policy",
    "make_on_policy_train",
    "make_vec_env",
    "monte_carlo_returns",
    "on_policy_learner",
    "over_envs",
    "policy_distribution",
    "pmean",
    "psum",
    "replica_key",
    "reset",
    "rollout",
    "sgd_epochs",
    "sgd_rule",
    "squared_value_term",
    "state_params",
    "update_obs_stats",
]
