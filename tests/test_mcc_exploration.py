"""The MountainCarContinuous exploration record (``experiments.bench.mcc_exploration``): a
``--quick`` run writes one row per agent with the fields docs/agents.md's table shows."""

from __future__ import annotations

import json

from experiments.bench import mcc_exploration

TABLE_FIELDS = ["agent", "variant", "exploration", "learning_starts", "obs_norm", "budget",
                "seeds", "goal_in_training", "solved", "mean_return"]  # fmt: skip


def test_quick_run_records_every_agent_with_its_settings(tmp_path):
    mcc_exploration.main(["--out", str(tmp_path), "--quick", "--eval-episodes", "1"])
    js = json.loads((tmp_path / "mcc_exploration.json").read_text())
    assert js["section"] == "mcc_exploration" and js["quick"] and js["complete"]
    assert js["command"].endswith(f"--out {tmp_path} --quick --eval-episodes 1")
    assert js["env"] == "MountainCarContinuous-v0" and js["solved_threshold"] == 90.0
    assert [r["agent"] for r in js["rows"]] == ["ddpg", "td3", "sac"]
    for row in js["rows"]:
        scalars = [k for k, v in row.items() if not isinstance(v, (list, dict))]
        assert scalars[:10] == TABLE_FIELDS  # what make_tables' generic renderer shows
        assert row["variant"] == "suite" and row["changes"] == {}
        assert row["seeds"] == 2 and row["budget"] == mcc_exploration.QUICK_STEPS
        assert len(row["per_seed_return"]) == len(row["first_goal_env_steps"]) == 2
        solved = sum(x > mcc_exploration.SOLVED for x in row["per_seed_return"])
        assert row["solved"] == solved and 0 <= row["goal_in_training"] <= 2
        mean = sum(row["per_seed_return"]) / 2
        assert abs(row["mean_return"] - mean) < 0.02
    assert js["rows"][2]["exploration"] == "alpha auto"
    assert js["rows"][0]["exploration"] == "noise std 1"


def test_goal_steps_finds_each_seeds_first_positive_return():
    import numpy as np

    steps = np.array([[10, 20, 30], [10, 20, 30]])
    returns = np.array([[np.nan, 55.0, -1.0], [-3.0, np.nan, -2.0]])
    assert mcc_exploration.goal_steps(steps, returns) == [20, None]
