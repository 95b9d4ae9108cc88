"""Action distributions as small pytrees (NamedTuples), batched over leading axes.

* :class:`Categorical` -- discrete actions from ``logits [..., n]``;
* :class:`DiagGaussian` -- continuous actions ``[..., d]``, independent per dimension
  (PPO's Gaussian policy; ``log_std`` may be state-independent and broadcast);
* :class:`TanhGaussian` -- ``a = tanh(u)``, ``u ~ N(mean, std)``: actions in ``(-1, 1)``
  with the change-of-variables correction of SAC (Haarnoja et al. 2018, appendix C):
  ``log pi(a) = log N(u) - sum_i log(1 - tanh(u_i)^2)``.

Every method works on arbitrary leading batch shapes; ``sample(key)`` draws one
independent sample per batch element from a single key. Log-probabilities and entropies
of the Gaussians sum over the last (action) axis.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

_LOG_2PI = math.log(2.0 * math.pi)


class Categorical(NamedTuple):
    """Categorical distribution over ``0 .. n - 1``."""

    logits: jax.Array  # [..., n]

    def sample(self, key: jax.Array) -> jax.Array:
        """``[...]`` int32 actions."""
        return jax.random.categorical(key, self.logits, axis=-1).astype(jnp.int32)

    def log_prob(self, action: jax.Array) -> jax.Array:
        """``log p(action)``, ``[...]``."""
        logp = jax.nn.log_softmax(self.logits, axis=-1)
        idx = jnp.asarray(action, jnp.int32)[..., None]
        return jnp.take_along_axis(logp, idx, axis=-1)[..., 0]

    def entropy(self) -> jax.Array:
        """``-sum_a p(a) log p(a)``, ``[...]``."""
        logp = jax.nn.log_softmax(self.logits, axis=-1)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)

    def mode(self) -> jax.Array:
        """The most likely action (greedy), ``[...]``."""
        return jnp.argmax(self.logits, axis=-1).astype(jnp.int32)

    def sample_and_log_prob(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        action = self.sample(key)
        return action, self.log_prob(action)


class DiagGaussian(NamedTuple):
    """Gaussian with diagonal covariance ``N(mean, exp(log_std)^2)``."""

    mean: jax.Array  # [..., d]
    log_std: jax.Array  # [..., d] (or broadcastable to it)

    def sample(self, key: jax.Array) -> jax.Array:
        """``[..., d]``."""
        noise = jax.random.normal(key, jnp.shape(self.mean), jnp.result_type(self.mean))
        return self.mean + jnp.exp(self.log_std) * noise

    def log_prob(self, action: jax.Array) -> jax.Array:
        """``sum_i log N(action_i; mean_i, std_i)``, ``[...]``."""
        z = (action - self.mean) * jnp.exp(-self.log_std)
        return jnp.sum(-0.5 * (z**2 + _LOG_2PI) - self.log_std, axis=-1)

    def entropy(self) -> jax.Array:
        """``sum_i (0.5 log(2 pi e) + log std_i)``, ``[...]``."""
        log_std = jnp.broadcast_to(self.log_std, jnp.shape(self.mean))
        return jnp.sum(0.5 * (1.0 + _LOG_2PI) + log_std, axis=-1)

    def mode(self) -> jax.Array:
        """The mean (deterministic action), ``[..., d]``."""
        return self.mean

    def sample_and_log_prob(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        action = self.sample(key)
        return action, self.log_prob(action)


def _log1m_tanh_sq(u: jax.Array) -> jax.Array:
    """``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))``, stable for large ``|u|``."""
    return 2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u))


class TanhGaussian(NamedTuple):
    """``a = tanh(u)``, ``u ~ N(mean, exp(log_std)^2)`` (SAC's squashed Gaussian).

    Actions lie in ``(-1, 1)``; rescale to the action bounds outside (an affine map adds
    a constant to ``log_prob`` that no learner needs). Prefer :meth:`sample_and_log_prob`
    over ``log_prob(sample(key))``: it uses the pre-squash ``u`` and avoids ``atanh`` of
    values rounded to ``+-1``. There is no closed-form entropy; SAC estimates it with
    ``-log_prob`` of a sample.
    """

    mean: jax.Array  # [..., d] pre-squash mean
    log_std: jax.Array  # [..., d] pre-squash log standard deviation

    @property
    def base(self) -> DiagGaussian:
        return DiagGaussian(self.mean, self.log_std)

    def sample(self, key: jax.Array) -> jax.Array:
        """``[..., d]`` in ``(-1, 1)``."""
        return jnp.tanh(self.base.sample(key))

    def sample_and_log_prob(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``(a, log pi(a))`` with the tanh correction; ``[..., d]`` and ``[...]``."""
        u = self.base.sample(key)
        return jnp.tanh(u), self.base.log_prob(u) - jnp.sum(_log1m_tanh_sq(u), axis=-1)

    def log_prob(self, action: jax.Array, eps: float = 1e-6) -> jax.Array:
        """``log pi(action)`` for given actions (clipped to ``[-1 + eps, 1 - eps]``)."""
        u = jnp.arctanh(jnp.clip(action, -1.0 + eps, 1.0 - eps))
        return self.base.log_prob(u) - jnp.sum(_log1m_tanh_sq(u), axis=-1)

    def mode(self) -> jax.Array:
        """``tanh(mean)`` (deterministic action for evaluation), ``[..., d]``."""
        return jnp.tanh(self.mean)


Distribution = Categorical | DiagGaussian | TanhGaussian

__all__ = ["Categorical", "DiagGaussian", "Distribution", "TanhGaussian"]
