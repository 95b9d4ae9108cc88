"""Section ``suite``: the classic-control suite, every agent on its tasks, 16 seeds per pair.

Runs :func:`experiments.classic_control.suite.main` with ``--gpu`` (16 seeds, full budgets,
4 workers). ``--quick``: one pair (A2C CartPole-v1), 2 seeds, its quick budget. Each pair's greedy evaluation return and its target (the suite's own) are kept.
"""

from __future__ import annotations

import tempfile

from experiments.bench.common import SectionArgs, section_main, target
from experiments.classic_control import suite as classic_control_suite

FULL = ["--gpu"]
# the cheapest pair at its quick budget (the suite's own tests cover the rest)
QUICK = [
    "--quick",
    "--seeds",
    "2",
    "--agents",
    "a2c",
    "--envs",
    "CartPole-v1",
    "--eval-episodes",
    "2",
    "--curve-points",
    "4",
]


def run(args: SectionArgs) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        summaries = classic_control_suite.main((QUICK if args.quick else FULL) + ["--out", tmp])
    known = [s["reached_target"] for s in summaries if s.get("reached_target") is not None]
    return {
        "pairs": summaries,
        "targets": {
            "suite_targets": target(
                "classic-control suite: pairs whose greedy return reaches the pair's target",
                "all pairs",
                sum(known),
                all(known) if known else None,
                pairs_with_target=len(known),
                pairs=len(summaries),
            ),
        },
        "suite_args": QUICK if args.quick else FULL,  # of classic_control.suite.main, in-process
    }


if __name__ == "__main__":
    section_main("suite", run)
