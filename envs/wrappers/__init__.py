"""Pure, composable environment wrappers.

Every wrapper is an :class:`~envs.core.Environment` that wraps another one, passes the *base*
env's ``params`` through unchanged and keeps its own state record around the inner state
(``state.env_state``). All are jit- and vmap-able. The usual stack for a learner::

    env = VecEnv(EpisodeStatistics(AutoReset(base_env)), num_envs)
    obs, state = env.reset(key, params)  # obs [N, *obs_shape]; ONE key, split inside
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)
    info["final_obs"]       # [N, *obs_shape] obs reached before the auto-reset
    info["episode_return"]  # [N] return of the episode that ended here (valid where done)
    info["episode_length"]  # [N] its length (valid where done)

Ordering rules:

* :class:`AutoReset` calls the inner ``reset``, which re-creates the inner wrappers' states.
  Wrappers whose state must survive episodes (:class:`NormalizeObservation`'s running
  statistics) therefore go *outside* ``AutoReset``; per-episode ones (:class:`TimeLimit`,
  :class:`PartialObservation`) go inside. :class:`EpisodeStatistics` works either way.
* Wrappers that change observations also transform ``info["final_obs"]`` when an inner
  ``AutoReset`` put it there, so ``final_obs`` always lives in the same space as ``obs``.
* :class:`VecEnv` keeps the per-env spaces (like Gymnasium's ``single_observation_space``);
  wrappers outside it see batched arrays and handle the extra leading axis.

Modules: :mod:`~envs.wrappers.base` (:class:`Wrapper`), :mod:`~envs.wrappers.episodes`
(auto-reset, time limits, episode statistics), :mod:`~envs.wrappers.vector` (:class:`VecEnv`),
:mod:`~envs.wrappers.observations` (normalisation, partial observability) and
:mod:`~envs.wrappers.actions` (clipping, rescaling). Import from the package:
``from envs.wrappers import AutoReset, VecEnv``.
"""

from envs.wrappers.actions import ClipAction, RescaleAction
from envs.wrappers.base import Wrapper
from envs.wrappers.episodes import (
    AutoReset,
    AutoResetState,
    EpisodeStatistics,
    EpisodeStatisticsState,
    TimeLimit,
    TimeLimitState,
)
from envs.wrappers.observations import (
    NormalizeObservation,
    NormalizeObservationState,
    ObsFn,
    PartialObservation,
    PartialObservationState,
    cartpole_no_velocity,
    gaussian_noise,
    keep_indices,
    pendulum_no_velocity,
)
from envs.wrappers.vector import VecEnv

__all__ = [
    "AutoReset",
    "AutoResetState",
    "ClipAction",
    "EpisodeStatistics",
    "EpisodeStatisticsState",
    "NormalizeObservation",
    "NormalizeObservationState",
    "ObsFn",
    "PartialObservation",
    "PartialObservationState",
    "RescaleAction",
    "TimeLimit",
    "TimeLimitState",
    "VecEnv",
    "Wrapper",
    "cartpole_no_velocity",
    "gaussian_noise",
    "keep_indices",
    "pendulum_no_velocity",
]
