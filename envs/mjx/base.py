"""Shared machinery of the MJX locomotion envs: model set-up, params, reset and step.

Each env is brax 0.14.2's env of the same name with ``backend="mjx"`` (same MJCF model,
solver options, frame skip, observation, reward, termination and defaults), rewritten on
``mujoco.mjx`` directly and put behind the :class:`envs.core.Environment` protocol:

* the episode time limit (brax's ``EpisodeWrapper``, 1000 steps) lives here and is
  reported as ``truncated``; ``terminated`` is a real fall (the healthy checks);
* physics constants researchers randomise (``geom_friction``, ``body_mass``, actuator
  gain and gear) are :class:`MJXParams` leaves written into the ``mjx.Model`` inside
  ``reset``/``step``, so ``jax.vmap`` over params varies the physics per env;
* reward weights, healthy ranges and the reset noise are params too (vmappable);
  switches that change shapes or control flow are constructor arguments.

A subclass names its XML, frame skip and root-position size, gives brax's default kwargs
(``_param_defaults``) and implements ``_reward`` (and ``_observation`` unless it is
``[qpos without the root position, qvel]``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import flax.struct
import jax
import jax.numpy as jnp
import mujoco

from envs.core import Environment, StepResult
from envs.mjx.assets import init_qpos, load_mj_model, unbounded_ranges
from envs.mjx.quiet_import import mjx
from envs.spaces import Box


@flax.struct.dataclass
class MJXState:
    """Env state: the MJX physics data after the last step and the episode step count."""

    data: mjx.Data  # brax's ``pipeline_state``
    time: jax.Array  # [] int32, env steps taken in this episode


@flax.struct.dataclass
class MJXParams:
    """Settings and physics constants shared by every MJX env (all leaves vmappable)."""

    max_steps: jax.Array  # [] int32 time limit: ``truncated`` once ``time >= max_steps``
    reset_noise_scale: jax.Array  # [] half-width (or std) of the reset noise
    forward_reward_weight: jax.Array  # [] weight of the forward velocity reward
    ctrl_cost_weight: jax.Array  # [] weight of sum(ctrl ** 2)
    geom_friction: jax.Array  # [ngeom, 3] sliding, torsional, rolling friction
    body_mass: jax.Array  # [nbody] (body 0 is the world)
    actuator_gain: jax.Array  # [nu] ``actuator_gainprm[:, 0]`` (force per unit ctrl)
    actuator_gear: jax.Array  # [nu] ``actuator_gear[:, 0]`` (joint torque per unit force)


@flax.struct.dataclass
class HealthyParams(MJXParams):
    """Params of envs that can fall (Ant, Hopper, Walker2d, Humanoid)."""

    healthy_reward: jax.Array  # [] reward per step while alive
    healthy_z_range: jax.Array  # [2] open range of the torso height that counts as alive


def _f32(x: Any) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.float32)


def reset_qvel_uniform(key: jax.Array, nv: int, scale: jax.Array) -> jax.Array:
    """qvel ~ U(-scale, scale) (brax's Hopper, Walker2d, Humanoid)."""
    return jax.random.uniform(key, (nv,), minval=-scale, maxval=scale)


def reset_qvel_normal(key: jax.Array, nv: int, scale: jax.Array) -> jax.Array:
    """qvel ~ scale * N(0, 1) (brax's Ant and HalfCheetah)."""
    return scale * jax.random.normal(key, (nv,))


class MJXEnv(Environment[MJXState, MJXParams]):
    """Base class of the MJX locomotion envs (see the module docstring).

    Subclasses set the class attributes, ``_param_defaults`` and ``_reward``, and override
    ``_observation`` / ``obs_size`` when the observation is more than ``[qpos, qvel]``.
    """

    xml: ClassVar[str]  # file in brax/envs/assets
    n_frames: ClassVar[int]  # physics steps per env step
    root_position_size: ClassVar[int]  # leading qpos entries hidden from the observation
    newton_one_iteration: ClassVar[bool] = False  # brax's mjx solver override (ant, humanoid)
    params_cls: ClassVar[type] = MJXParams
    reset_qvel = staticmethod(reset_qvel_uniform)

    def __init__(
        self,
        *,
        exclude_current_positions_from_observation: bool = True,
        terminate_when_unhealthy: bool = True,
        max_steps: int = 1000,
        n_frames: int | None = None,
        **params: Any,
    ):
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive int, got {max_steps!r}")
        if n_frames is not None:
            if not isinstance(n_frames, int) or n_frames < 1:
                raise ValueError(f"n_frames must be a positive int, got {n_frames!r}")
            self.n_frames = n_frames
        self.exclude_current_positions = exclude_current_positions_from_observation
        self.terminate_when_unhealthy = terminate_when_unhealthy
        self.mj_model = load_mj_model(self.xml)
        if self.newton_one_iteration:
            # brax's Ant/Humanoid with backend="mjx": Newton, 1 iteration, 4 line-search
            # iterations, Euler damping disabled (brax overwrites the flags).
            opt = self.mj_model.opt
            opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
            opt.disableflags = mujoco.mjtDisableBit.mjDSBL_EULERDAMP
            opt.iterations = 1
            opt.ls_iterations = 4
        unbounded_ranges(self.mj_model)
        self.mjx_model = mjx.put_model(self.mj_model, impl="jax")
        self._data0 = mjx.make_data(self.mjx_model)
        self.init_qpos = jnp.asarray(init_qpos(self.mj_model), dtype=jnp.float32)
        self._default_params = self._make_default_params(max_steps, params)

    # ----------------------------------------------------------------- params / model

    def _param_defaults(self) -> dict[str, Any]:
        """brax's default kwargs of this env (reward weights, ranges, noise)."""
        return {}

    def _make_default_params(self, max_steps: int, overrides: dict[str, Any]) -> MJXParams:
        m = self.mj_model
        values = {
            "max_steps": jnp.asarray(max_steps, dtype=jnp.int32),
            "forward_reward_weight": 1.0,
            "geom_friction": m.geom_friction,
            "body_mass": m.body_mass,
            "actuator_gain": m.actuator_gainprm[:, 0],
            "actuator_gear": m.actuator_gear[:, 0],
            **self._param_defaults(),
        }
        unknown = sorted(set(overrides) - set(values))
        if unknown:
            raise ValueError(
                f"{type(self).__name__} got unknown arguments {unknown}; "
                f"params are {sorted(values)}"
            )
        values.update(overrides)
        values = {k: v if k == "max_steps" else _f32(v) for k, v in values.items()}
        fields = set(self.params_cls.__dataclass_fields__)
        missing = fields - set(values)
        if missing:  # a subclass bug, not user input
            raise TypeError(f"{type(self).__name__} has no defaults for {sorted(missing)}")
        return self.params_cls(**{k: values[k] for k in fields})

    @property
    def default_params(self) -> MJXParams:
        return self._default_params

    def model(self, params: MJXParams) -> mjx.Model:
        """The ``mjx.Model`` with ``params``' physics constants written in."""
        m = self.mjx_model
        return m.replace(
            geom_friction=params.geom_friction,
            body_mass=params.body_mass,
            actuator_gainprm=m.actuator_gainprm.at[:, 0].set(params.actuator_gain),
            actuator_gear=m.actuator_gear.at[:, 0].set(params.actuator_gear),
        )

    @property
    def dt(self) -> float:
        """Seconds per env step: ``timestep * n_frames``."""
        return float(self.mj_model.opt.timestep) * self.n_frames

    # ----------------------------------------------------------------------- protocol

    def observation_space(self, params: MJXParams | None = None) -> Box:
        return Box(-jnp.inf, jnp.inf, (self.obs_size,))

    def action_space(self, params: MJXParams | None = None) -> Box:
        return Box(-1.0, 1.0, (self.mj_model.nu,))

    def reset(self, key: jax.Array, params: MJXParams | None = None) -> tuple[jax.Array, MJXState]:
        params = self._params(params)
        model = self.model(params)
        _, key_q, key_qd = jax.random.split(key, 3)  # brax's split
        scale = params.reset_noise_scale
        qpos = self.init_qpos + jax.random.uniform(
            key_q, (self.mj_model.nq,), minval=-scale, maxval=scale
        )
        qvel = self.reset_qvel(key_qd, self.mj_model.nv, scale)
        # Kinematics only: all the observation needs. The next step starts with a full
        # forward pass (collisions, constraints, accelerations), so the dynamics are those
        # of brax's reset (``mjx.forward``), while a reset computed under ``vmap`` every
        # step (auto-reset) costs a fraction of one.
        data = self._data0.replace(qpos=qpos, qvel=qvel)
        data = mjx.com_vel(model, mjx.com_pos(model, mjx.kinematics(model, data)))
        zero_ctrl = jnp.zeros(self.mj_model.nu, dtype=jnp.float32)
        obs = self._observation(model, data, zero_ctrl, params)
        return obs, MJXState(data=data, time=jnp.zeros((), jnp.int32))

    def step(
        self,
        key: jax.Array,
        state: MJXState,
        action: jax.Array,
        params: MJXParams | None = None,
    ) -> StepResult:
        del key  # deterministic dynamics
        params = self._params(params)
        nu = self.mj_model.nu
        if jnp.shape(action) != (nu,):
            raise ValueError(
                f"{type(self).__name__}.step expects an action of shape ({nu},), got "
                f"{jnp.shape(action)} (vmap the env for batches)"
            )
        model = self.model(params)
        ctrl = self._ctrl(model, jnp.asarray(action, jnp.float32))
        data = self.physics_step(model, state.data, ctrl)
        reward, healthy, info = self._reward(model, state.data, data, ctrl, params)
        obs = self._observation(model, data, ctrl, params)
        time = state.time + 1
        if self.terminate_when_unhealthy:
            terminated = jnp.logical_not(healthy)
        else:
            terminated = jnp.zeros((), bool)
        truncated = jnp.logical_and(time >= params.max_steps, jnp.logical_not(terminated))
        state = MJXState(data=data, time=time)
        return obs, state, reward, terminated, truncated, info

    # ------------------------------------------------------------------ shared pieces

    def physics_step(self, model: mjx.Model, data: mjx.Data, ctrl: jax.Array) -> mjx.Data:
        """``n_frames`` MJX steps holding ``ctrl`` (brax's ``pipeline_step``)."""

        def substep(d: mjx.Data, _: None) -> tuple[mjx.Data, None]:
            return mjx.step(model, d.replace(ctrl=ctrl)), None

        return jax.lax.scan(substep, data, None, length=self.n_frames)[0]

    def _ctrl(self, model: mjx.Model, action: jax.Array) -> jax.Array:
        """Map the policy's action in ``[-1, 1]`` to the MuJoCo ``ctrl`` (identity here)."""
        return action

    def _healthy_z(self, data: mjx.Data, params: HealthyParams) -> jax.Array:
        """brax's height check on the torso (body 1): ``low <= z <= high``."""
        z = data.xpos[1, 2]
        low, high = params.healthy_z_range[0], params.healthy_z_range[1]
        return jnp.logical_not(jnp.logical_or(z < low, z > high))

    def _alive_bonus(self, healthy: jax.Array, params: HealthyParams) -> jax.Array:
        """``healthy_reward`` (always when episodes end on a fall, else only while healthy)."""
        if self.terminate_when_unhealthy:
            return params.healthy_reward
        return params.healthy_reward * healthy

    def _env_dt(self, model: mjx.Model) -> jax.Array:
        """Env step in seconds, float32 as in brax (``timestep * n_frames``)."""
        return model.opt.timestep * self.n_frames

    def _torso_velocity(self, model: mjx.Model, data0: mjx.Data, data: mjx.Data) -> jax.Array:
        """Torso (body 1) velocity ``[3]`` over the env step, by finite difference."""
        return (data.xpos[1] - data0.xpos[1]) / self._env_dt(model)

    def _ctrl_cost(self, ctrl: jax.Array, params: MJXParams) -> jax.Array:
        return params.ctrl_cost_weight * jnp.sum(jnp.square(ctrl))

    def _qpos_obs(self, qpos: jax.Array) -> jax.Array:
        """``qpos`` without the root position (unless the env was built to keep it)."""
        return qpos[self.root_position_size :] if self.exclude_current_positions else qpos

    # --------------------------------------------------------------- subclass hooks

    @property
    def obs_size(self) -> int:
        """Observation length (default: ``qpos`` without the root position, then ``qvel``)."""
        skip = self.root_position_size if self.exclude_current_positions else 0
        return self.mj_model.nq - skip + self.mj_model.nv

    def _observation(
        self, model: mjx.Model, data: mjx.Data, ctrl: jax.Array, params: MJXParams
    ) -> jax.Array:
        """Default observation: ``[qpos (without the root position), qvel]``."""
        return jnp.concatenate([self._qpos_obs(data.qpos), data.qvel])

    def _reward(
        self,
        model: mjx.Model,
        data0: mjx.Data,
        data: mjx.Data,
        ctrl: jax.Array,
        params: MJXParams,
    ) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
        """``(reward, healthy, info)`` of the step from ``data0`` to ``data``."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_frames={self.n_frames}, dt={self.dt:g})"


def stack_params(params: list[MJXParams]) -> MJXParams:
    """Stack a list of params into one batched pytree (leading axis), for ``vmap``."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *params)


__all__ = [
    "HealthyParams",
    "MJXEnv",
    "MJXParams",
    "MJXState",
    "reset_qvel_normal",
    "reset_qvel_uniform",
    "stack_params",
]
