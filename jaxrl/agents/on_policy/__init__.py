"""The pieces every on-policy agent (REINFORCE, A2C, PPO, PQN) is built from.

* :mod:`.rollout`: vectorised envs and :func:`rollout`, a policy run for ``T`` steps in ``N``
  envs giving a :class:`Trajectory` ``[T, N]`` (``terminated`` / ``truncated`` apart,
  ``final_obs`` before the auto-reset);
* :mod:`.advantages`: advantages and returns of a trajectory per env (GAE, lambda-returns,
  Monte-Carlo returns), ``[T, N]``;
* :mod:`.sgd`: one :func:`gradient_step`, and :func:`sgd_epochs` of shuffled minibatches;
* :mod:`.config`: the configs' derived sizes (:class:`RolloutBudget`) and shared checks;
* :mod:`.parallel`: data-parallel helpers (``pmean``/``psum`` over a named axis);
* :mod:`.loop`: the plug-in, :class:`OnPolicyAgent`, and the one rollout-and-learn loop
  (:func:`make_on_policy_train`) and evaluation policy (:func:`make_on_policy_policy`), which
  each learner module's ``make_train`` / ``make_policy`` call with its agent;
* :mod:`.actor_critic`: the agent of A2C and PPO (GAE on separate policy/value networks),
  parametrised by the learner's update rule.
"""

from jaxrl.agents.on_policy import actor_critic as _actor_critic
from jaxrl.agents.on_policy import advantages as _advantages
from jaxrl.agents.on_policy import config as _config
from jaxrl.agents.on_policy import loop as _loop
from jaxrl.agents.on_policy import parallel as _parallel
from jaxrl.agents.on_policy import rollout as _rollout
from jaxrl.agents.on_policy import sgd as _sgd
from jaxrl.agents.on_policy.actor_critic import *  # noqa: F403
from jaxrl.agents.on_policy.advantages import *  # noqa: F403
from jaxrl.agents.on_policy.config import *  # noqa: F403
from jaxrl.agents.on_policy.loop import *  # noqa: F403
from jaxrl.agents.on_policy.parallel import *  # noqa: F403
from jaxrl.agents.on_policy.rollout import *  # noqa: F403
from jaxrl.agents.on_policy.sgd import *  # noqa: F403

# The package's API: its modules' ``__all__``, each stated once in its module.
__all__ = sorted(
    [
        *_actor_critic.__all__,
        *_advantages.__all__,
        *_config.__all__,
        *_loop.__all__,
        *_parallel.__all__,
        *_rollout.__all__,
        *_sgd.__all__,
    ]
)
