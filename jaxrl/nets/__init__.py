"""Networks of every learner, one convention (flax.linen; activations named by strings).

* :mod:`jaxrl.nets.layers`: torsos (:class:`MLP`, :class:`CNN`, :func:`torso_for`), the
  orthogonal initialiser and :data:`ACTIVATIONS`.
* :mod:`jaxrl.nets.heads`: policy and value heads of the on-policy learners.
* :mod:`jaxrl.nets.qnets`: Q-functions and actors of the off-policy learners.
* :mod:`jaxrl.nets.distributions`: the action distributions the heads return.
"""

from jaxrl.nets.distributions import (
    Categorical,
    DiagGaussian,
    Distribution,
    SoftplusTanhNormal,
    TanhGaussian,
)
from jaxrl.nets.heads import (
    POLICY_DISTRIBUTIONS,
    ActorCritic,
    CategoricalPolicy,
    GaussianPolicy,
    TanhNormalPolicy,
    ValueNet,
    actor_critic_for,
    policy_for,
)
from jaxrl.nets.layers import (
    ACTIVATIONS,
    CNN,
    MLP,
    Activation,
    activation_fn,
    orthogonal,
    torso_for,
)
from jaxrl.nets.qnets import (
    ContinuousCritic,
    CriticEnsemble,
    DeterministicActor,
    DiscreteQNetwork,
    GaussianActor,
)

__all__ = [
    "ACTIVATIONS",
    "CNN",
    "MLP",
    "POLICY_DISTRIBUTIONS",
    "Activation",
    "ActorCritic",
    "Categorical",
    "CategoricalPolicy",
    "ContinuousCritic",
    "CriticEnsemble",
    "DeterministicActor",
    "DiagGaussian",
    "DiscreteQNetwork",
    "Distribution",
    "GaussianActor",
    "GaussianPolicy",
    "SoftplusTanhNormal",
    "TanhGaussian",
    "TanhNormalPolicy",
    "ValueNet",
    "activation_fn",
    "actor_critic_for",
    "orthogonal",
    "policy_for",
    "torso_for",
]
