"""jaxrl: reinforcement learning as pure, jit- and vmap-able JAX programs.

Subpackages: :mod:`jaxrl.dp` (dynamic programming), :mod:`jaxrl.tabular` (tabular TD),
:mod:`jaxrl.agents` (deep RL), :mod:`jaxrl.sweep` (seed x hyperparameter sweeps).
"""

from jaxrl.training import Trainer

__version__ = "0.1.0"

__all__ = ["Trainer", "__version__"]
