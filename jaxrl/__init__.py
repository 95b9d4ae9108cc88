"""jaxrl: reinforcement learning as pure, jit- and vmap-able JAX programs.

The jittable library: :mod:`jaxrl.dp` (dynamic programming), :mod:`jaxrl.tabular` (tabular
TD), :mod:`jaxrl.agents` (deep RL), :mod:`jaxrl.nets` (networks). The host-side workflow:
:mod:`jaxrl.workflow` (sweeps, run directories, checkpoints, plots), and on top of it the
command line, :mod:`jaxrl.cli`.
"""

from jaxrl.training import Trainer

__version__ = "0.1.0"


def load_policy(run_dir, run: int = 0, checkpoint: int | None = None):
    """``policy(obs, key=None) -> action`` of a trained run of a ``jaxrl train`` run directory
    (greedy when ``key`` is None); see :func:`jaxrl.workflow.policy.load_policy`."""
    from jaxrl.workflow.policy import load_policy as load  # (keeps `import jaxrl` light)

    return load(run_dir, run, checkpoint)


__all__ = ["Trainer", "__version__", "load_policy"]
