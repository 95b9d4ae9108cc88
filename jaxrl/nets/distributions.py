"""Action distributions as small pytrees (NamedTuples), batched over leading axes.

* :class:`Categorical` -- discrete actions from ``logits [..., n]``;
* :class:`DiagGaussian` -- continuous actions ``[..., d]``, independent per dimension
  (PPO's Gaussian policy; ``log_std`` may be state-independent and broadcast);
* :class:`TanhGaussian` -- ``a = tanh(u)``, ``u ~ N(mean, std)``: actions in ``(-1, 1)``
  with the change-of-variables correction of SAC (Haarnoja et al. 2018, appendix C):
  ``log pi(a) = log N(u) - sum_i log(1 - tanh(u_i)^2)``;
* :class:`SoftplusTanhNormal` -- brax PPO's ``NormalTanhDistribution``: a state-dependent
  scale ``softplus(raw_scale) + 0.001`` and a tanh *postprocess*; it works on the
  pre-tanh sample ``u`` (stored by the learner, squashed only when sent to the env).

The on-policy learners use ``sample``, ``log_prob``, ``entropy(key)``, ``mode`` and
``postprocess`` (the map from a sample to the env's action; identity except for
:class:`SoftplusTanhNormal`). ``mode`` is already postprocessed.

Every method works on arbitrary leading batch shapes; ``sample(key)`` draws one
independent sample per batch element from a single key. Log-probabilities and entropies
of the Gaussians sum over the last (action) axis.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

_LOG_2PI = math.log(2.0 * math.pi)


def _sample_and_log_prob(dist: Any, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(a, dist.log_prob(a))`` of one ``a = dist.sample(key)``: the ``sample_and_log_prob``
    of the distributions whose ``log_prob`` is that of their samples."""
    action = dist.sample(key)
    return action, dist.log_prob(action)


def _identity(action: jax.Array) -> jax.Array:
    """The env's action of a sample: the sample itself (``postprocess`` of most distributions)."""
    return action


MIN_SCALE = 0.001  # SoftplusTanhNormal's smallest scale (brax's min_std)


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

    def entropy(self, key: jax.Array | None = None) -> jax.Array:
        """``-sum_a p(a) log p(a)``, ``[...]`` (exact; ``key`` is ignored)."""
        del key
        logp = jax.nn.log_softmax(self.logits, axis=-1)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)

    def mode(self) -> jax.Array:
        """The most likely action (greedy), ``[...]``."""
        return jnp.argmax(self.logits, axis=-1).astype(jnp.int32)

    sample_and_log_prob = _sample_and_log_prob
    postprocess = staticmethod(_identity)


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

    def entropy(self, key: jax.Array | None = None) -> jax.Array:
        """``sum_i (0.5 log(2 pi e) + log std_i)``, ``[...]`` (exact; ``key`` is ignored)."""
        del key
        log_std = jnp.broadcast_to(self.log_std, jnp.shape(self.mean))
        return jnp.sum(0.5 * (1.0 + _LOG_2PI) + log_std, axis=-1)

    def mode(self) -> jax.Array:
        """The mean (deterministic action), ``[..., d]``."""
        return self.mean

    sample_and_log_prob = _sample_and_log_prob
    postprocess = staticmethod(_identity)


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


class SoftplusTanhNormal(NamedTuple):
    """brax PPO's policy distribution (``brax.training.distribution.NormalTanhDistribution``):
    ``u ~ N(loc, scale^2)`` with ``scale = softplus(raw_scale) + MIN_SCALE`` (brax's
    ``min_std``), action ``tanh(u)``.

    Unlike :class:`TanhGaussian` its samples and log-probabilities are those of the
    *pre-tanh* ``u``, which the learner stores; :meth:`postprocess` squashes ``u`` into
    ``(-1, 1)`` for the env. ``log_prob(u) = log N(u) - sum_i log(1 - tanh(u_i)^2)``;
    the entropy has no closed form and is estimated as brax does, the Gaussian entropy
    plus the log-Jacobian ``sum_i log(1 - tanh(u_i)^2)`` at one sample ``u``.
    """

    loc: jax.Array  # [..., d] pre-tanh mean
    raw_scale: jax.Array  # [..., d] pre-softplus scale (network output)

    @property
    def base(self) -> DiagGaussian:
        """``N(loc, scale^2)`` of the pre-tanh ``u``."""
        return DiagGaussian(self.loc, jnp.log(jax.nn.softplus(self.raw_scale) + MIN_SCALE))

    def sample(self, key: jax.Array) -> jax.Array:
        """Pre-tanh ``u``, ``[..., d]`` (the env gets :meth:`postprocess` of it)."""
        return self.base.sample(key)

    def log_prob(self, u: jax.Array) -> jax.Array:
        """``log pi(tanh(u))`` of a pre-tanh ``u [..., d]``, ``[...]``."""
        return self.base.log_prob(u) - jnp.sum(_log1m_tanh_sq(u), axis=-1)

    sample_and_log_prob = _sample_and_log_prob  # (u, log_prob(u)) of a pre-tanh u

    def entropy(self, key: jax.Array) -> jax.Array:
        """One-sample estimate ``H(N(loc, scale)) + sum_i log(1 - tanh(u_i)^2)``, ``u`` drawn
        with ``key`` (reparametrised, so gradients flow through it), ``[...]``."""
        u = self.sample(key)
        return self.base.entropy() + jnp.sum(_log1m_tanh_sq(u), axis=-1)

    def mode(self) -> jax.Array:
        """``tanh(loc)`` (deterministic action, already postprocessed), ``[..., d]``."""
        return jnp.tanh(self.loc)

    @staticmethod
    def postprocess(u: jax.Array) -> jax.Array:
        """The env's action of a sample: ``tanh(u)`` in ``(-1, 1)``."""
        return jnp.tanh(u)


Distribution = Categorical | DiagGaussian | TanhGaussian | SoftplusTanhNormal

__all__ = ["Categorical", "DiagGaussian", "Distribution", "SoftplusTanhNormal", "TanhGaussian"]
