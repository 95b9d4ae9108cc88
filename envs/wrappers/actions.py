"""Action transforms for continuous (``Box``) action spaces: clipping and rescaling."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import Environment, StepResult
from envs.spaces import Box, Space
from envs.wrappers.base import Wrapper


def _box_bounds(space: Space, wrapper: str) -> tuple[jax.Array, jax.Array]:
    if not isinstance(space, Box):
        raise ValueError(f"{wrapper} needs a Box action space, got {type(space).__name__}")
    low = jnp.broadcast_to(jnp.asarray(space.low, jnp.float32), space.shape)
    high = jnp.broadcast_to(jnp.asarray(space.high, jnp.float32), space.shape)
    return low, high


class ClipAction(Wrapper):
    """Clip continuous actions to the inner env's ``Box`` before stepping.

    Any real action is accepted; unlike Gymnasium (which then reports an unbounded space) the
    exposed ``action_space`` stays the inner ``Box``, so agents can still read its bounds.
    """

    def __init__(self, env: Environment):
        super().__init__(env)
        _box_bounds(env.action_space(env.default_params), "ClipAction")

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        low, high = _box_bounds(self.env.action_space(params), "ClipAction")
        return self.env.step(key, state, jnp.clip(action, low, high), params)


class RescaleAction(Wrapper):
    """Accept actions in ``[low, high]`` (default ``[-1, 1]``) and map them affinely to the
    inner env's ``Box``: ``env_low + (a - low) * (env_high - env_low) / (high - low)``.

    No clipping (wrap in :class:`ClipAction` for that: ``ClipAction(RescaleAction(env))``).
    """

    def __init__(self, env: Environment, low: float = -1.0, high: float = 1.0):
        super().__init__(env)
        if not low < high:
            raise ValueError(f"RescaleAction needs low < high, got low={low}, high={high}")
        space = env.action_space(env.default_params)
        _box_bounds(space, "RescaleAction")  # type check only
        # NumPy, not jnp: the wrapper may be built inside a jit trace (sweeps build the
        # trainer there), where a jnp bool would be a tracer.
        if not (
            np.isfinite(np.asarray(space.low)).all() and np.isfinite(np.asarray(space.high)).all()
        ):
            raise ValueError("RescaleAction needs a bounded Box action space")
        self.low, self.high = float(low), float(high)

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        env_low, env_high = _box_bounds(self.env.action_space(params), "RescaleAction")
        scale = (env_high - env_low) / (self.high - self.low)
        return self.env.step(key, state, env_low + (action - self.low) * scale, params)

    def action_space(self, params: Any = None) -> Box:
        space = self.env.action_space(params)
        return Box(self.low, self.high, space.shape, jnp.float32)


__all__ = ["ClipAction", "RescaleAction"]
