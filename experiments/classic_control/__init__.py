"""The classic-control suite: every deep-RL agent on the classic-control tasks.

* :mod:`.configs`: the tuned (agent, env) entries, their budgets and targets;
* ``python -m experiments.classic_control.suite``: trains and evaluates them, many seeds at once;
* ``python -m experiments.classic_control.pqn_targets``: PQN's greedy-evaluation targets.
"""

__all__: list[str] = []
