"""The gradient steps of the on-policy agents.

:func:`gradient_step` is one step of ``loss_fn`` on a batch (gradients averaged over the
data-parallel axis when one is named); :func:`sgd_epochs` is PPO's and PQN's schedule of
those steps: ``epochs`` passes over the batch, each a fresh permutation cut into
``num_minibatches`` minibatches. A2C and REINFORCE take one :func:`gradient_step` on the
whole batch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax

from jaxrl.agents.on_policy.parallel import pmean
from jaxrl.agents.optim import apply_gradients
from jaxrl.training import Metrics

LossFn = Callable[[Any, Any], tuple[jax.Array, Metrics]]  # (params, batch) -> (loss, metrics)


def gradient_step(
    loss_fn: LossFn,
    optimizer: optax.GradientTransformation,
    params: Any,
    opt_state: Any,
    batch: Any,
    axis_name: str | None = None,
) -> tuple[Any, Any, Metrics]:
    """``(params, opt_state, metrics)`` after one optimizer step on ``grad loss_fn(params,
    batch)`` (``pmean`` over ``axis_name`` first)."""
    grads, metrics = jax.grad(loss_fn, has_aux=True)(params, batch)
    grads = pmean(grads, axis_name)
    params, opt_state = apply_gradients(optimizer, grads, opt_state, params)
    return params, opt_state, metrics


def sgd_epochs(
    key: jax.Array,
    params: Any,
    opt_state: Any,
    batch: Any,
    loss_fn: LossFn,
    optimizer: optax.GradientTransformation,
    *,
    epochs: int,
    num_minibatches: int,
    axis_name: str | None = None,
    minibatch_keys: bool = False,
) -> tuple[Any, Any, Metrics]:
    """``epochs`` passes over ``batch`` (leaves ``[B, ...]``), each a fresh permutation cut
    into ``num_minibatches`` gradient steps of ``loss_fn(params, minibatch)`` (leaves
    ``[B / num_minibatches, ...]``); metrics averaged over all steps. With
    ``minibatch_keys`` every step gets a fresh key too, ``loss_fn(params, (minibatch, key))``
    (brax's per-minibatch loss key), split from the epoch's key beside the permutation's."""
    size = jax.tree.leaves(batch)[0].shape[0]

    def minibatch_step(carry, minibatch):
        params, opt_state, metrics = gradient_step(loss_fn, optimizer, *carry, minibatch, axis_name)
        return (params, opt_state), metrics

    def epoch(carry, key):
        if minibatch_keys:
            key, key_steps = jax.random.split(key)
        perm = jax.random.permutation(key, size)
        shape = (num_minibatches, size // num_minibatches)
        minibatches = jax.tree.map(lambda x: x[perm].reshape(shape + x.shape[1:]), batch)
        if minibatch_keys:
            minibatches = (minibatches, jax.random.split(key_steps, num_minibatches))
        return jax.lax.scan(minibatch_step, carry, minibatches)

    keys = jax.random.split(key, epochs)
    (params, opt_state), metrics = jax.lax.scan(epoch, (params, opt_state), keys)
    return params, opt_state, jax.tree.map(jnp.mean, metrics)


__all__ = ["LossFn", "gradient_step", "sgd_epochs"]
