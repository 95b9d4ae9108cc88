"""Classic-control environments: float32 JAX ports of Gymnasium's ``classic_control`` suite.

Same dynamics, constants, observations, rewards, termination rules and time limits as
Gymnasium 1.x (``CartPole-v1``, ``Acrobot-v1``, ``MountainCar-v0``,
``MountainCarContinuous-v0``, ``Pendulum-v1``). Physics constants and the time limit
``max_steps_in_episode`` live in each env's ``EnvParams`` (vmappable); the time limit is
reported as ``truncated`` and never together with ``terminated``.
"""

from envs.classic_control.acrobot import Acrobot, AcrobotParams, AcrobotState
from envs.classic_control.cartpole import CartPole, CartPoleParams, CartPoleState
from envs.classic_control.mountain_car import (
    MountainCar,
    MountainCarContinuous,
    MountainCarContinuousParams,
    MountainCarParams,
    MountainCarState,
)
from envs.classic_control.pendulum import Pendulum, PendulumParams, PendulumState

__all__ = [
    "Acrobot",
    "AcrobotParams",
    "AcrobotState",
    "CartPole",
    "CartPoleParams",
    "CartPoleState",
    "MountainCar",
    "MountainCarContinuous",
    "MountainCarContinuousParams",
    "MountainCarParams",
    "MountainCarState",
    "Pendulum",
    "PendulumParams",
    "PendulumState",
]
