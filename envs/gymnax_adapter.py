"""Run gymnax environments through the ``envs`` protocol.

gymnax is an *optional* dependency (``pip install gymnax``; it pulls seaborn and pandas, and
gymnax 1.0.1 pins ``gymnasium<1.4``). :class:`GymnaxAdapter` works on any gymnax-style object
(``reset_env`` / ``step_env`` / spaces), so only :func:`from_gymnax` needs gymnax itself::

    env, params = from_gymnax("Breakout-MinAtar")
    env = VecEnv(EpisodeStatistics(AutoReset(env)), 16)

How gymnax's outputs are mapped:

* The adapter calls gymnax's ``reset_env`` / ``step_env``, **not** ``reset`` / ``step``:
  gymnax's ``step`` auto-resets (computing a reset every step). Our base envs never
  auto-reset; wrap the adapter in :class:`envs.wrappers.AutoReset` as for any other env.
* gymnax >= 1.0 (envs with ``is_truncated``): ``step_env``'s flag is the true termination;
  ``truncated = is_truncated(state) & ~terminated``.
* gymnax < 1.0 (no ``is_truncated``): ``step_env`` returns one ``done`` that folds in the time
  limit. It is split by the step counter: ``truncated = done & (state.time >=
  params.max_steps_in_episode)``, ``terminated = done & ~truncated``. A true terminal that
  happens exactly at the limit is therefore reported as truncation (the old API cannot tell).
* gymnax spaces become :mod:`envs.spaces` ``Discrete`` / ``Box``; other spaces raise
  ``ValueError``. ``reward`` is cast to float32, the flags to bool; ``info`` is passed through.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from envs.core import Environment, StepResult
from envs.spaces import Box, Discrete, Space

_INSTALL_HINT = (
    "gymnax is not installed; it is an optional dependency of envs.gymnax_adapter. "
    "Install it with `pip install gymnax` (note: gymnax 1.0.1 requires gymnasium<1.4)."
)


def _convert_space(space: Any) -> Space:
    kind = type(space).__name__
    if kind == "Discrete":
        return Discrete(int(space.n), jnp.dtype(getattr(space, "dtype", jnp.int32)))
    if kind == "Box":
        return Box(space.low, space.high, tuple(space.shape), jnp.dtype(space.dtype))
    raise ValueError(f"GymnaxAdapter supports Discrete and Box spaces only, got {kind}")


class GymnaxAdapter(Environment):
    """Wrap a gymnax environment object as an :class:`envs.core.Environment`.

    ``params`` and ``state`` are gymnax's own pytrees (vmappable as usual). See the module
    docstring for how ``terminated`` / ``truncated`` are derived.
    """

    def __init__(self, gymnax_env: Any):
        missing = [
            m for m in ("reset_env", "step_env", "default_params") if not hasattr(gymnax_env, m)
        ]
        if missing:
            raise ValueError(
                f"GymnaxAdapter needs a gymnax environment; {type(gymnax_env).__name__} "
                f"lacks {', '.join(missing)}"
            )
        self.gymnax_env = gymnax_env
        # gymnax >= 1.0 separates the time limit (is_truncated) from termination.
        self.splits_truncation = hasattr(gymnax_env, "is_truncated")

    @property
    def name(self) -> str:
        return self.gymnax_env.name

    @property
    def default_params(self) -> Any:
        return self.gymnax_env.default_params

    def reset(self, key: jax.Array, params: Any = None) -> tuple[jax.Array, Any]:
        return self.gymnax_env.reset_env(key, self._params(params))

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any = None) -> StepResult:
        params = self._params(params)
        obs, state, reward, done, info = self.gymnax_env.step_env(key, state, action, params)
        done = jnp.asarray(done, bool)
        if self.splits_truncation:
            terminated = done
            truncated = jnp.logical_and(
                jnp.asarray(self.gymnax_env.is_truncated(state, params), bool), ~terminated
            )
        else:
            truncated = jnp.logical_and(done, state.time >= params.max_steps_in_episode)
            terminated = jnp.logical_and(done, ~truncated)
        reward = jnp.asarray(reward, jnp.float32)
        return obs, state, reward, terminated, truncated, dict(info)

    def observation_space(self, params: Any = None) -> Space:
        return _convert_space(self.gymnax_env.observation_space(self._params(params)))

    def action_space(self, params: Any = None) -> Space:
        return _convert_space(self.gymnax_env.action_space(self._params(params)))


def from_gymnax(name: str, **kwargs: Any) -> tuple[GymnaxAdapter, Any]:
    """``gymnax.make(name, **kwargs)`` wrapped: returns ``(GymnaxAdapter(env), params)``."""
    try:
        import gymnax
    except ImportError as err:
        raise ImportError(_INSTALL_HINT) from err
    if name not in gymnax.registered_envs:
        raise ValueError(f"Unknown gymnax environment {name!r}; known: {gymnax.registered_envs}")
    env, params = gymnax.make(name, **kwargs)
    return GymnaxAdapter(env), params


__all__ = ["GymnaxAdapter", "from_gymnax"]
