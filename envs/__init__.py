"""Pure-function environments: tabular MDPs, classic control and MJX locomotion.

``envs`` imports nothing from ``jaxrl``. Every environment follows the protocol of
:class:`envs.core.Environment`; build one by name with :func:`envs.make`, add your own with
:func:`envs.register`.
"""

from envs.core import Environment, StepResult
from envs.registry import make, register, registered_names
from envs.spaces import Box, Discrete, Space

__all__ = [
    "Box",
    "Discrete",
    "Environment",
    "Space",
    "StepResult",
    "make",
    "register",
    "registered_names",
]
