"""The optimizer of every deep learner and the one function that applies its gradients.

:func:`make_optimizer` is Adam (Kingma & Ba, 2015), optionally behind global-norm gradient
clipping (Pascanu et al., 2013); the learning rate may be a number, a traced array (sweeps)
or an optax schedule. :func:`apply_gradients` is the gradient step all learners share.

:func:`clip_by_global_norm` is ``optax.clip_by_global_norm``'s clipping in fewer kernels:
optax reduces every leaf separately (one reduction per leaf, then a chain of adds) and
divides every leaf by the norm (a division kernel per leaf that does not fuse into Adam);
here the squared norm is one reduction over the concatenated leaves and every leaf is
multiplied by one scalar factor, which XLA fuses into Adam's moment updates. On the
``CartPole`` PPO SGD step this removes ~30 of the ~130 kernels (CPU HLO). The same math; the
results agree with optax's to float32 rounding (the summation order and ``t * (c / n)`` for
``(t / n) * c`` differ by a few ulp; unclipped updates are returned unchanged).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax


def clip_by_global_norm(max_norm: float | jax.Array) -> optax.GradientTransformation:
    """Scale updates by ``max_norm / ||g||`` when their global norm ``||g|| = sqrt(sum of
    squares over all leaves)`` reaches ``max_norm`` (``optax.clip_by_global_norm``'s rule and
    state, :class:`optax.EmptyState`); real-valued leaves, any shapes, ``max_norm`` may be
    traced."""

    def update_fn(updates: Any, state: optax.EmptyState, params: Any = None):
        del params
        leaves = jax.tree.leaves(updates)
        if not leaves:
            return updates, state
        flat = jnp.concatenate([jnp.ravel(x) for x in leaves])  # fused into the reduction
        norm = jnp.sqrt(jnp.sum(jnp.square(flat)))
        keep = norm < max_norm
        # The masked division keeps the unused branch's gradient finite (as optax does).
        scale = jnp.where(keep, 1.0, max_norm / jnp.where(keep, 1.0, norm))
        return jax.tree.map(lambda t: t * scale.astype(t.dtype), updates), state

    return optax.GradientTransformation(optax.init_empty_state, update_fn)


def make_optimizer(
    learning_rate: float | jax.Array | optax.Schedule,
    max_grad_norm: float | jax.Array | None = None,
    *,
    eps: float = 1e-8,
) -> optax.GradientTransformation:
    """Adam with ``eps``, behind :func:`clip_by_global_norm` ``(max_grad_norm)`` unless it is None."""
    adam = optax.adam(learning_rate, eps=eps)
    if max_grad_norm is None:
        return adam
    return optax.chain(clip_by_global_norm(max_grad_norm), adam)


def apply_gradients(
    optimizer: optax.GradientTransformation, grads: Any, opt_state: Any, params: Any
) -> tuple[Any, Any]:
    """One optimizer step: ``(params + update(grads), new opt_state)``."""
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


__all__ = ["apply_gradients", "clip_by_global_norm", "make_optimizer"]
