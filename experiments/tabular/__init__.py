"""Tabular RL experiments with ``jaxrl.tabular``, many seeds at once: Sutton & Barto (2018)
chapter 6 figures and two studies of our own.

Each module is a script, ``python -m experiments.tabular.<name> [--seeds N] [--out DIR]``,
writing a figure, a JSON summary and CSV tables under ``results/tabular_<name>/``:
``random_walk`` (Example 6.2), ``windy`` (Example 6.5), ``cliff_walking`` (Example 6.6),
``max_bias`` (Example 6.7), ``td_control_alpha`` (Figure 6.3), ``exploration`` (epsilon-greedy
vs Boltzmann) and ``model_based`` (certainty-equivalence control vs Q-learning).
:mod:`.common` and :mod:`.plotting` are their shared pieces.
"""

__all__: list[str] = []
