"""Section ``suite``: the classic-control suite, every agent on its tasks, 16 seeds per pair.

Runs :func:`experiments.classic_control_suite.main` with ``--gpu`` (16 seeds, full budgets,
4 workers). ``--quick``: two pairs (PPO CartPole-v1, SAC Pendulum-v1), 2 seeds, small
budgets. Each pair's greedy evaluation return and its target (the suite's own) are kept.
"""

from __future__ import annotations

import tempfile

from experiments import classic_control_suite
from experiments.bench.common import SectionArgs, section_main, target

FULL = ["--gpu"]
QUICK_PAIRS = [("ppo", "CartPole-v1"), ("sac", "Pendulum-v1")]


def run(args: SectionArgs) -> dict:
    summaries = []
    with tempfile.TemporaryDirectory() as tmp:
        if args.quick:
            for agent, env in QUICK_PAIRS:
                argv = ["--quick", "--seeds", "2", "--agents", agent, "--envs", env,
                        "--eval-episodes", "2", "--curve-points", "4", "--out", tmp]  # fmt: skip
                summaries += classic_control_suite.main(argv)
        else:
            summaries = classic_control_suite.main(FULL + ["--out", tmp])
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
        },  # fmt: skip
        "command_detail": "python -m experiments.classic_control_suite "
        + ("--quick --seeds 2 (2 pairs)" if args.quick else " ".join(FULL)),
    }


if __name__ == "__main__":
    section_main("suite", run)
