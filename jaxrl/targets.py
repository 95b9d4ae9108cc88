"""Target-network updates: Polyak averaging and periodic (hard) copies.

Both are pure functions of parameter pytrees; ``tau`` and ``step`` may be traced (a sweep
can vmap over ``tau``), so there is no Python control flow on them.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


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


__all__ = ["periodic_update", "polyak_update"]
