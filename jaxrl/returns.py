"""Returns and advantages of one trajectory ``[T]`` (rlax-style; ``vmap`` over batch axes).

Every function takes the same truncation-aware description of a trajectory segment:

* ``reward_t [T]``: reward of the transition ``s_t, a_t -> s'_t``;
* ``value_t [T]``: ``V(s_t)``;
* ``next_value_t [T]``: ``V(s'_t)`` of the observation *reached* by ``a_t`` -- at an
  episode end that is ``info["final_obs"]``, not the auto-reset observation, so
  ``next_value_t == value_{t+1}`` only where the episode goes on;
* ``terminated_t [T]``: ``s'_t`` is terminal -- never bootstrap from it;
* ``truncated_t [T]``: the episode was cut (time limit) at ``s'_t`` -- bootstrap from
  ``next_value_t`` and do not look further ahead (the next step belongs to a new episode).

The end of the segment is treated like a truncation: every function bootstraps there from
``next_value_{T-1}``. Pass ``next_value_t = 0`` for pure Monte-Carlo returns (REINFORCE
without a critic); ``gamma`` and ``lambda_`` may be traced arrays.

:func:`discounted_sum` is the plain backward recursion ``G_t = r_t + discount_t G_{t+1}`` on
per-step discounts (what tabular Monte Carlo and :func:`gae_advantages` use). Inputs are checked with ``chex`` (rank
1, equal shapes) before tracing.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def _f32(x: jax.Array) -> jax.Array:
    return jnp.asarray(x, jnp.float32)


def _check_trajectory(*arrays: jax.Array) -> None:
    """``chex`` checks of one trajectory: every array ``[T]``, all of the same ``T >= 1``."""
    chex.assert_rank(arrays, 1)
    chex.assert_equal_shape(arrays)
    if arrays[0].shape[0] < 1:
        raise ValueError("a trajectory needs at least one step (T >= 1)")


def discounted_sum(
    reward_t: jax.Array, discount_t: jax.Array, bootstrap: jax.Array | float
) -> jax.Array:
    """``G_t = r_t + discount_t G_{t+1}`` backwards from ``G_T = bootstrap``, ``[T]``.

    ``discount_t`` is ``gamma (1 - terminated_t)`` of step ``t`` (padding steps after an
    episode's end carry ``reward 0, discount 1``). Keeps the dtype of ``reward_t``.
    """
    _check_trajectory(reward_t, discount_t)
    chex.assert_rank(bootstrap, 0)

    def step(g, x):
        r, d = x
        g = r + d * g
        return g, g

    init = jnp.asarray(bootstrap, reward_t.dtype)
    _, g = jax.lax.scan(step, init, (reward_t, discount_t), reverse=True)
    return g


def td_errors(
    reward_t: jax.Array,
    value_t: jax.Array,
    next_value_t: jax.Array,
    terminated_t: jax.Array,
    gamma: float | jax.Array,
) -> jax.Array:
    """``delta_t = r_t + gamma (1 - terminated_t) V(s'_t) - V(s_t)``, ``[T]``."""
    _check_trajectory(reward_t, value_t, next_value_t, terminated_t)
    not_term = 1.0 - _f32(terminated_t)
    return _f32(reward_t) + gamma * not_term * _f32(next_value_t) - _f32(value_t)


def gae_advantages(
    reward_t: jax.Array,
    value_t: jax.Array,
    next_value_t: jax.Array,
    terminated_t: jax.Array,
    truncated_t: jax.Array,
    gamma: float | jax.Array,
    lambda_: float | jax.Array,
) -> jax.Array:
    """Generalised advantage estimates (Schulman et al. 2016, eq. 16), ``[T]``.

    ``A_t = delta_t + gamma lambda (1 - terminated_t)(1 - truncated_t) A_{t+1}``,
    ``A_T = 0``. Value targets are ``A_t + V(s_t)`` (the lambda-return).
    """
    _check_trajectory(reward_t, value_t, next_value_t, terminated_t, truncated_t)
    delta = td_errors(reward_t, value_t, next_value_t, terminated_t, gamma)
    cont = (1.0 - _f32(terminated_t)) * (1.0 - _f32(truncated_t))
    return discounted_sum(delta, gamma * lambda_ * cont, 0.0)


def lambda_returns(
    reward_t: jax.Array,
    next_value_t: jax.Array,
    terminated_t: jax.Array,
    truncated_t: jax.Array,
    gamma: float | jax.Array,
    lambda_: float | jax.Array,
) -> jax.Array:
    """``G_t = r_t + gamma (1 - term_t) [(1 - l_t) V(s'_t) + l_t G_{t+1}]``, ``[T]``.

    ``l_t = lambda_ (1 - truncated_t)`` and ``l_{T-1} = 0`` (Sutton & Barto eq. 12.18,
    recursive form). ``lambda_ = 1`` gives discounted returns, ``lambda_ = 0`` TD(0)
    targets. Equals ``gae_advantages + value_t`` when ``value_{t+1} == next_value_t``
    wherever the episode continues.
    """
    _check_trajectory(reward_t, next_value_t, terminated_t, truncated_t)
    reward_t, next_value_t = _f32(reward_t), _f32(next_value_t)
    not_term = 1.0 - _f32(terminated_t)
    lam_t = lambda_ * (1.0 - _f32(truncated_t))

    def step(g_next, x):
        r, nv, nt, lam = x
        g = r + gamma * nt * ((1.0 - lam) * nv + lam * g_next)
        return g, g

    xs = (reward_t, next_value_t, not_term, lam_t)
    # Seeding the carry with V(s'_{T-1}) makes the last step bootstrap whatever l_{T-1} is.
    _, g = jax.lax.scan(step, next_value_t[-1], xs, reverse=True)
    return g


def discounted_returns(
    reward_t: jax.Array,
    next_value_t: jax.Array,
    terminated_t: jax.Array,
    truncated_t: jax.Array,
    gamma: float | jax.Array,
) -> jax.Array:
    """Monte-Carlo returns ``G_t = sum_k gamma^k r_{t+k}`` to the episode's end, ``[T]``.

    Bootstraps ``gamma^{k+1} V(s'_{t+k})`` only where the episode was truncated or the
    segment ends; ``0`` after termination.
    """
    return lambda_returns(reward_t, next_value_t, terminated_t, truncated_t, gamma, 1.0)


def n_step_bootstrap(
    reward_t: jax.Array,
    terminated_t: jax.Array,
    truncated_t: jax.Array,
    gamma: float | jax.Array,
    n: int,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The pieces of n-step targets: ``(reward_sum_t, discount_t, bootstrap_index_t)``.

    For each ``t`` the window ``t .. t + m - 1`` stops early at the first step that
    terminates, truncates or ends the segment (``m <= n``). Then
    ``target_t = reward_sum_t + discount_t * V(s'_{bootstrap_index_t})`` with
    ``reward_sum_t = sum_{k<m} gamma^k r_{t+k}``, ``discount_t = gamma^m`` (``0`` if the
    window ends in termination) and ``bootstrap_index_t = t + m - 1`` (int32), so a
    replay learner can evaluate ``V`` (e.g. a target network) on the stored next
    observation later. All three are ``[T]``.
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}")
    _check_trajectory(reward_t, terminated_t, truncated_t)
    reward_t = _f32(reward_t)
    horizon = reward_t.shape[0]
    t = jnp.arange(horizon)
    ended = jnp.logical_or(terminated_t, truncated_t).at[-1].set(True)
    reward_sum = jnp.zeros_like(reward_t)
    last = t
    alive = jnp.ones(horizon, bool)
    for k in range(n):
        j = jnp.minimum(t + k, horizon - 1)
        take = jnp.logical_and(alive, t + k < horizon)
        reward_sum = reward_sum + jnp.where(take, gamma**k * reward_t[j], 0.0)
        last = jnp.where(take, j, last)
        alive = jnp.logical_and(take, ~ended[j])
    not_term = 1.0 - _f32(jnp.asarray(terminated_t)[last])
    discount = gamma ** (last - t + 1).astype(jnp.float32) * not_term
    return reward_sum, discount, last.astype(jnp.int32)


def n_step_returns(
    reward_t: jax.Array,
    next_value_t: jax.Array,
    terminated_t: jax.Array,
    truncated_t: jax.Array,
    gamma: float | jax.Array,
    n: int,
) -> jax.Array:
    """n-step bootstrapped returns (Sutton & Barto eq. 7.1), truncation-aware, ``[T]``.

    See :func:`n_step_bootstrap`; ``n = 1`` gives TD(0) targets.
    """
    chex.assert_equal_shape([reward_t, next_value_t])
    reward_sum, discount, last = n_step_bootstrap(reward_t, terminated_t, truncated_t, gamma, n)
    return reward_sum + discount * _f32(next_value_t)[last]


__all__ = [
    "discounted_returns",
    "discounted_sum",
    "gae_advantages",
    "lambda_returns",
    "n_step_bootstrap",
    "n_step_returns",
    "td_errors",
]
