"""Bootstrapped TD targets and target-network updates.

:func:`bootstrap_target` is the one-step target every off-policy agent regresses onto;
:func:`polyak_update` and :func:`periodic_update` move the target networks that produce its
next-state values. All are pure functions (of arrays and parameter pytrees); ``gamma``,
``tau`` and ``step`` may be traced (a sweep can vmap over them), so there is no Python
control flow on them.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def bootstrap_target(
    r_t: jax.Array, terminated_t: jax.Array, v_t: jax.Array, gamma: jax.Array | float
) -> jax.Array:
    """One-step TD target ``r_t + gamma (1 - terminated_t) v_t`` (any matching shapes).

    ``v_t`` is the value of the *next* observation (``final_obs``); truncated steps keep the
    bootstrap, true terminals drop it.
    """
    return r_t + gamma * (1.0 - terminated_t.astype(jnp.float32)) * v_t


def polyak_update(target: Any, online: Any, tau: jax.Array | float) -> Any:
    """``target <- tau * online + (1 - tau) * target`` leaf by leaf (``tau = 1``: hard copy)."""
    return jax.tree.map(lambda t, o: (tau * o + (1.0 - tau) * t).astype(t.dtype), target, online)


def periodic_update(
    target: Any,
    online: Any,
    step: jax.Array | int,
    period: jax.Array | int,
    tau: jax.Array | float = 1.0,
) -> Any:
    """Polyak update with ``tau`` when ``step % period == 0``, else ``target`` unchanged.

    With ``tau = 1`` this is DQN's hard copy every ``period`` steps (Mnih et al., 2015);
    with ``period = 1`` it is the soft update of DDPG/TD3/SAC (Lillicrap et al., 2016).
    """
    due = jnp.asarray(step) % period == 0
    updated = polyak_update(target, online, tau)
    return jax.tree.map(lambda u, t: jnp.where(due, u, t), updated, target)


__all__ = ["bootstrap_target", "periodic_update", "polyak_update"]
