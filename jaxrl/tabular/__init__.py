"""Tabular TD learning, Monte Carlo and certainty-equivalence control (Sutton & Barto ch. 5-6).

Learners run on any env of the common protocol with ``Discrete`` observation and action
spaces (every :mod:`envs.tabular` problem through :class:`envs.tabular.TabularEnv`):

    from jaxrl.tabular import TabularConfig, make_train
    trainer = make_train(TabularConfig(algorithm="sarsa", alpha=0.5), env, env_params)
    result = jax.jit(jax.vmap(trainer))(jax.random.split(jax.random.key(0), 100))

Modules: :mod:`~jaxrl.tabular.updates` (one-transition update rules), :mod:`~jaxrl.tabular.
policies` (epsilon-greedy, Boltzmann), :mod:`~jaxrl.tabular.model_based` (count model +
planning), :mod:`~jaxrl.tabular.learner` (tables, behaviour, one learning transition),
:mod:`~jaxrl.tabular.train` (episode and step loops), :mod:`~jaxrl.tabular.evaluate`
(greedy rollouts).
"""

from jaxrl.tabular.config import ALGORITHMS, TabularConfig
from jaxrl.tabular.evaluate import Rollout, greedy_rollout
from jaxrl.tabular.policies import (
    behaviour_probs,
    boltzmann_probs,
    epsilon_greedy_probs,
    greedy_probs,
    sample_action,
)
from jaxrl.tabular.train import Tables, TabularCarry, TabularResult, make_policy, make_train
from jaxrl.tabular.updates import (
    double_q_learning,
    double_q_learning_update,
    expected_sarsa,
    expected_sarsa_update,
    first_visits,
    mc_update,
    q_learning,
    q_learning_update,
    sarsa,
    sarsa_update,
    td0_update,
    td_learning,
)

__all__ = [
    "ALGORITHMS",
    "Rollout",
    "TabularCarry",
    "TabularConfig",
    "TabularResult",
    "Tables",
    "behaviour_probs",
    "boltzmann_probs",
    "double_q_learning",
    "double_q_learning_update",
    "epsilon_greedy_probs",
    "expected_sarsa",
    "expected_sarsa_update",
    "first_visits",
    "greedy_probs",
    "greedy_rollout",
    "make_policy",
    "make_train",
    "mc_update",
    "q_learning",
    "q_learning_update",
    "sample_action",
    "sarsa",
    "sarsa_update",
    "td0_update",
    "td_learning",
]
