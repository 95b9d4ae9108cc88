"""The off-policy agents' shared machinery (DQN, DDPG, TD3, SAC).

* :mod:`.config`: :class:`OffPolicyConfig`, the fields of the shared loop.
* :mod:`.loop`: :func:`make_off_policy_train`, the collect-and-learn loop around an
  :class:`OffPolicyAgent` (``init``, ``explore``, ``learn``) with an on-device replay buffer.
* :mod:`.policy`: :func:`make_off_policy_policy`, the evaluation policy on the base env.
* :mod:`.continuous`: the networks, initialisation, critic step, trainer and policy of the
  continuous-control agents DDPG, TD3 and SAC (each acts through one
  ``select(params, obs, key)``).

:func:`~jaxrl.targets.bootstrap_target` and the space checks of :mod:`jaxrl.agents.spaces`
are re-exported for the agents.
"""

from jaxrl.agents.off_policy.config import OffPolicyConfig
from jaxrl.agents.off_policy.continuous import ActorCriticParams
from jaxrl.agents.off_policy.loop import (
    OffPolicyAgent,
    OffPolicyCarry,
    make_off_policy_train,
    wrap_env,
)
from jaxrl.agents.off_policy.policy import make_off_policy_policy
from jaxrl.agents.optim import make_optimizer
from jaxrl.agents.spaces import check_action_space, obs_shape
from jaxrl.targets import bootstrap_target

__all__ = [
    "ActorCriticParams",
    "OffPolicyAgent",
    "OffPolicyCarry",
    "OffPolicyConfig",
    "bootstrap_target",
    "check_action_space",
    "make_off_policy_policy",
    "make_off_policy_train",
    "make_optimizer",
    "obs_shape",
    "wrap_env",
]
