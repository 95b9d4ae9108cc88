"""MuJoCo XLA (MJX) locomotion envs matching brax's ``backend="mjx"`` envs.

``Ant``, ``HalfCheetah``, ``Hopper``, ``Walker2d`` and ``Humanoid`` (registered in
:mod:`envs.registry` as ``"ant"``, ``"halfcheetah"``, ``"hopper"``, ``"walker2d"``,
``"humanoid"``) follow :class:`envs.core.Environment`; physics constants live in the
params (see :class:`MJXParams`), so ``jax.vmap`` over params randomises the physics.
"""

from envs.mjx.base import HealthyParams, MJXEnv, MJXParams, MJXState, stack_params
from envs.mjx.locomotion import (
    Ant,
    HalfCheetah,
    Hopper,
    HopperParams,
    Humanoid,
    PlanarParams,
    Walker2d,
)

__all__ = [
    "Ant",
    "HalfCheetah",
    "HealthyParams",
    "Hopper",
    "HopperParams",
    "Humanoid",
    "MJXEnv",
    "MJXParams",
    "MJXState",
    "PlanarParams",
    "Walker2d",
    "stack_params",
]
