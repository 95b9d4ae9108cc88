"""brax's five MJX locomotion tasks: Ant, HalfCheetah, Hopper, Walker2d, Humanoid.

Each class mirrors ``brax.envs.get_environment(name, backend="mjx")`` of brax 0.14.2:
constructor keyword arguments are brax's (numeric ones become :class:`MJXParams` fields,
e.g. ``Ant(ctrl_cost_weight=0.1)``), and observations, rewards and the healthy checks
follow brax's code line by line (body 1 is the torso; ``data.xpos`` is MuJoCo's
forward-kinematics output, computed before the last integration step, as in brax).
"""

from __future__ import annotations

import math

import flax.struct
import jax
import jax.numpy as jnp

from envs.mjx.base import HealthyParams, MJXEnv, reset_qvel_normal
from envs.mjx.quiet_import import mjx


@flax.struct.dataclass
class PlanarParams(HealthyParams):
    """Walker2d's params: a torso pitch range on top of the height range."""

    healthy_angle_range: jax.Array  # [2] open range of qpos[2] (torso pitch)


@flax.struct.dataclass
class HopperParams(PlanarParams):
    """Hopper's params: additionally every ``qpos[2:]``/``qvel`` entry in an open range."""

    healthy_state_range: jax.Array  # [2]


def _info(**values: jax.Array) -> dict[str, jax.Array]:
    return {k: jnp.asarray(v, jnp.float32) for k, v in values.items()}


class Ant(MJXEnv):
    """Quadruped on a free joint, rewarded for +x velocity (obs 27, action 8)."""

    xml = "ant.xml"
    n_frames = 5
    root_position_size = 2  # x, y
    newton_one_iteration = True
    params_cls = HealthyParams
    reset_qvel = staticmethod(reset_qvel_normal)

    def _param_defaults(self):
        return {
            "ctrl_cost_weight": 0.5,
            "healthy_reward": 1.0,
            "healthy_z_range": (0.2, 1.0),
            "reset_noise_scale": 0.1,
        }

    def _reward(self, model, data0, data, ctrl, params):
        velocity = self._torso_velocity(model, data0, data)
        forward = params.forward_reward_weight * velocity[0]
        healthy = self._healthy_z(data, params)
        alive = self._alive_bonus(healthy, params)
        ctrl_cost = self._ctrl_cost(ctrl, params)
        reward = forward + alive - ctrl_cost  # brax's contact cost is 0 for MJX
        info = _info(
            reward_forward=forward,
            reward_survive=alive,
            reward_ctrl=-ctrl_cost,
            x_position=data.xpos[1, 0],
            y_position=data.xpos[1, 1],
            x_velocity=velocity[0],
            y_velocity=velocity[1],
        )
        return reward, healthy, info


class HalfCheetah(MJXEnv):
    """Planar cheetah, rewarded for +x velocity; never terminates (obs 17, action 6)."""

    xml = "half_cheetah.xml"
    n_frames = 5
    root_position_size = 1  # x
    reset_qvel = staticmethod(reset_qvel_normal)

    def _param_defaults(self):
        return {"ctrl_cost_weight": 0.1, "reset_noise_scale": 0.1}

    def _reward(self, model, data0, data, ctrl, params):
        x_velocity = self._torso_velocity(model, data0, data)[0]
        forward = params.forward_reward_weight * x_velocity
        ctrl_cost = self._ctrl_cost(ctrl, params)
        info = _info(
            reward_run=forward,
            reward_ctrl=-ctrl_cost,
            x_position=data.xpos[1, 0],
            x_velocity=x_velocity,
        )
        return forward - ctrl_cost, jnp.ones((), bool), info


class _PlanarWalker(MJXEnv):
    """Shared by Walker2d and Hopper: planar robots that fall out of a height/pitch range."""

    n_frames = 4
    root_position_size = 1  # x

    def _observation(self, model, data, ctrl, params):
        """qpos with the root z replaced by the torso height, then clipped qvel."""
        qpos = self._qpos_obs(data.qpos.at[1].set(data.xpos[1, 2]))
        return jnp.concatenate([qpos, jnp.clip(data.qvel, -10.0, 10.0)])

    def _healthy(self, data, params) -> jax.Array:
        """Open ranges on torso height and pitch (brax's check)."""
        z, angle = data.xpos[1, 2], data.qpos[2]
        z_low, z_high = params.healthy_z_range[0], params.healthy_z_range[1]
        a_low, a_high = params.healthy_angle_range[0], params.healthy_angle_range[1]
        return (z > z_low) & (z < z_high) & (angle > a_low) & (angle < a_high)

    def _reward(self, model, data0, data, ctrl, params):
        x_velocity = self._torso_velocity(model, data0, data)[0]
        forward = params.forward_reward_weight * x_velocity
        healthy = self._healthy(data, params)
        alive = self._alive_bonus(healthy, params)
        ctrl_cost = self._ctrl_cost(ctrl, params)
        info = _info(
            reward_forward=forward,
            reward_ctrl=-ctrl_cost,
            reward_healthy=alive,
            x_position=data.xpos[1, 0],
            x_velocity=x_velocity,
        )
        return forward + alive - ctrl_cost, healthy, info


class Walker2d(_PlanarWalker):
    """Planar biped, rewarded for +x velocity (obs 17, action 6)."""

    xml = "walker2d.xml"
    params_cls = PlanarParams

    def _param_defaults(self):
        return {
            "ctrl_cost_weight": 1e-3,
            "healthy_reward": 1.0,
            "healthy_z_range": (0.8, 2.0),
            "healthy_angle_range": (-1.0, 1.0),
            "reset_noise_scale": 5e-3,
        }


class Hopper(_PlanarWalker):
    """Planar one-legged hopper; also falls when any ``qpos[2:]``/``qvel`` entry leaves
    ``healthy_state_range`` (obs 11, action 3)."""

    xml = "hopper.xml"
    params_cls = HopperParams

    def _param_defaults(self):
        return {
            "ctrl_cost_weight": 1e-3,
            "healthy_reward": 1.0,
            "healthy_z_range": (0.7, math.inf),
            "healthy_angle_range": (-0.2, 0.2),
            "healthy_state_range": (-100.0, 100.0),
            "reset_noise_scale": 5e-3,
        }

    def _healthy(self, data, params) -> jax.Array:
        state = jnp.concatenate([data.qpos[2:], data.qvel])
        low, high = params.healthy_state_range[0], params.healthy_state_range[1]
        in_range = jnp.all((state > low) & (state < high))
        return in_range & super()._healthy(data, params)


class Humanoid(MJXEnv):
    """3-D humanoid with brax's 244-dim observation (positions, velocities, per-body
    inertia and velocity about the centre of mass, actuator torques); action 17."""

    xml = "humanoid.xml"
    n_frames = 5
    root_position_size = 2  # x, y
    newton_one_iteration = True
    params_cls = HealthyParams

    def _param_defaults(self):
        return {
            "forward_reward_weight": 1.25,
            "ctrl_cost_weight": 0.1,
            "healthy_reward": 5.0,
            "healthy_z_range": (1.0, 2.0),
            "reset_noise_scale": 1e-2,
        }

    @property
    def obs_size(self) -> int:
        """qpos, qvel, then per body (world excluded) 10 inertia + 6 velocity, then torques."""
        return super().obs_size + (self.mj_model.nbody - 1) * 16 + self.mj_model.nv

    def _ctrl(self, model, action):
        """Scale ``[-1, 1]`` to the actuators' ``ctrlrange`` (brax's Humanoid)."""
        low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
        return (action + 1) * (high - low) * 0.5 + low

    @staticmethod
    def _com(model: mjx.Model, data: mjx.Data) -> jax.Array:
        """Centre of mass ``[3]`` of all bodies (from their inertial-frame positions)."""
        mass = model.body_mass[1:]
        return jnp.sum(mass[:, None] * data.xipos[1:], axis=0) / jnp.sum(mass)

    @staticmethod
    def _actuator_torque(model: mjx.Model, data: mjx.Data, ctrl: jax.Array) -> jax.Array:
        """Joint torques ``[nv]`` of the (joint-transmission) actuators, ``brax.actuator.to_tau``."""
        m = model
        jnt = m.actuator_trnid[:, 0]
        q, qd = data.qpos[m.jnt_qposadr[jnt]], data.qvel[m.jnt_dofadr[jnt]]
        # Unenforced ranges are (-inf, inf) in the model (envs.mjx.assets.unbounded_ranges).
        ctrl = jnp.clip(ctrl, m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
        gear = m.actuator_gear[:, 0]
        has_bias = jnp.asarray(m.actuator_biastype != 0)
        bias_q = m.actuator_biasprm[:, 1] * has_bias
        bias_qd = m.actuator_biasprm[:, 2] * has_bias
        force = m.actuator_gainprm[:, 0] * ctrl + gear * (q * bias_q + qd * bias_qd)
        force_range = m.actuator_forcerange
        force = jnp.clip(force, force_range[:, 0], force_range[:, 1]) * gear
        return jnp.zeros(m.nv, force.dtype).at[m.jnt_dofadr[jnt]].add(force)

    def _observation(self, model, data, ctrl, params):
        mass = model.body_mass[1:]  # [B]
        com = self._com(model, data)
        # Inertia of each body about the centre of mass, in the world frame (parallel axes).
        r = data.xipos[1:] - com  # [B, 3]
        rot = data.ximat[1:].reshape(-1, 3, 3)
        inertia = jnp.einsum("bij,bj,bkj->bik", rot, model.body_inertia[1:], rot)
        shift = jnp.sum(r * r, -1)[:, None, None] * jnp.eye(3) - r[:, :, None] * r[:, None, :]
        inertia = inertia + mass[:, None, None] * shift
        com_inertia = jnp.concatenate([inertia.reshape(-1, 9), mass[:, None]], axis=1)
        # Linear velocity of each body's centre of mass (cvel is about the root's subtree com).
        ang, lin = data.cvel[1:, :3], data.cvel[1:, 3:]
        root_com = data.subtree_com[model.body_rootid[1:]]
        vel = lin - jnp.cross(data.xipos[1:] - root_com, ang)
        com_velocity = jnp.concatenate([mass[:, None] * vel / jnp.sum(mass), ang], axis=1)
        torque = self._actuator_torque(model, data, ctrl)
        qpos = self._qpos_obs(data.qpos)
        return jnp.concatenate([qpos, data.qvel, com_inertia.ravel(), com_velocity.ravel(), torque])

    def _reward(self, model, data0, data, ctrl, params):
        com_before, com_after = self._com(model, data0), self._com(model, data)
        velocity = (com_after - com_before) / self._env_dt(model)
        forward = params.forward_reward_weight * velocity[0]
        healthy = self._healthy_z(data, params)
        alive = self._alive_bonus(healthy, params)
        ctrl_cost = self._ctrl_cost(ctrl, params)
        info = _info(
            reward_linvel=forward,
            reward_quadctrl=-ctrl_cost,
            reward_alive=alive,
            x_position=com_after[0],
            y_position=com_after[1],
            x_velocity=velocity[0],
            y_velocity=velocity[1],
        )
        return forward + alive - ctrl_cost, healthy, info


__all__ = ["Ant", "HalfCheetah", "Hopper", "HopperParams", "Humanoid", "PlanarParams", "Walker2d"]
