"""Experiments built on jaxrl, one subfolder per subject; every script runs as a module,
``python -m experiments.<sub>.<name>``, and takes its arguments the same way
(:mod:`experiments.cli`: ``--out``, ``--quick``, ``--seeds``).

* ``tabular/``: Sutton & Barto chapter 6-8 reproductions (``python -m experiments.tabular.windy``);
* ``dp/``: dynamic programming on the textbook MDPs and Garnet batches (``make run``);
* ``classic_control/``: every deep-RL agent on the classic-control suite; PQN's targets;
* ``mjx/``: PPO on the MJX locomotion envs (training, rendering, brax's settings);
* ``bench/``: benchmarks; the GPU report (``python -m experiments.bench.gpu_report``) and its
  sections.

Nothing in ``envs/`` or ``jaxrl/`` imports this package.
"""

__all__ = ["cli"]
