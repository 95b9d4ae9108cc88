"""The optimizer of every deep learner and the one function that applies its gradients.

:func:`make_optimizer` is Adam (Kingma & Ba, 2015), optionally behind global-norm gradient
clipping (Pascanu et al., 2013); the learning rate may be a number, a traced array (sweeps)
or an optax schedule. :func:`apply_gradients` is the gradient step all learners share.
"""

from __future__ import annotations

from typing import Any

import jax
import optax


def make_optimizer(
    learning_rate: float | jax.Array | optax.Schedule,
    max_grad_norm: float | jax.Array | None = None,
    *,
    eps: float = 1e-8,
) -> optax.GradientTransformation:
    """Adam with ``eps``, behind ``clip_by_global_norm(max_grad_norm)`` unless it is None."""
    adam = optax.adam(learning_rate, eps=eps)
    if max_grad_norm is None:
        return adam
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), adam)


def apply_gradients(
    optimizer: optax.GradientTransformation, grads: Any, opt_state: Any, params: Any
) -> tuple[Any, Any]:
    """One optimizer step: ``(params + update(grads), new opt_state)``."""
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


__all__ = ["apply_gradients", "make_optimizer"]
