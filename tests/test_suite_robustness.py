"""The suite-robustness record (``experiments.bench.suite_robustness``): the block-of-4
windows, the verdict, the JSON of a quick run, and the committed CPU record's verdict."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from experiments.bench import suite_robustness as sr
from experiments.classic_control.configs import get_entry
from jaxrl.workflow.runs import plain

RECORD = Path(__file__).resolve().parents[1] / "benchmarks" / "cpu" / "suite_robustness.json"


def suite_config(entry) -> dict:
    """A config as the record writes it (JSON: tuples become lists)."""
    return json.loads(
        json.dumps({type(entry.config).__name__: plain(dataclasses.asdict(entry.config))})
    )


def test_block_means_are_every_window_of_consecutive_seeds():
    per_seed = [500, 500, 500, 500, 100, 500, 500, 300]
    # windows 0-3, 1-4, 2-5, 3-6, 4-7 by hand
    want = [500.0, 400.0, 400.0, 400.0, 350.0]
    np.testing.assert_allclose(sr.block_means(per_seed, 4), want)
    np.testing.assert_allclose(sr.block_means([1.0, 3.0], 4), [2.0])  # fewer seeds: one mean


def test_criterion_needs_the_mean_and_every_window():
    # DQN CartPole at b3aa542, seeds 0-3: 269, 500, 347, 183 (mean 325) fails both parts
    bad = sr.criterion([269.0, 500.0, 347.0, 183.0], 450.0, 400.0, 4)
    assert bad["mean"] == pytest.approx(324.75) and not bad["mean_ok"] and not bad["robust"]
    # mean 456.25 >= 450 but seeds 4-7 average 350: not robust
    per_seed = [500.0] * 4 + [200.0, 500.0, 500.0, 200.0] + [500.0] * 8
    got = sr.criterion(per_seed, 450.0, 400.0, 4)
    assert got["mean"] == pytest.approx(462.5) and got["mean_ok"]
    assert got["min_block_mean"] == 350.0 and got["min_block_seeds"] == [4, 7]
    assert not got["blocks_ok"] and not got["robust"]
    assert sr.criterion([500.0] * 16, 450.0, 400.0, 4)["robust"]


def test_pairs_are_suite_pairs_with_a_target():
    assert sr.parse_pairs("dqn:CartPole-v1, pqn:Acrobot-v1") == [
        ("dqn", "CartPole-v1"),
        ("pqn", "Acrobot-v1"),
    ]
    for bad in ("dqn", "dqn:Pendulum-v1", "sac:MountainCarContinuous-v0", ""):
        with pytest.raises(ValueError):
            sr.parse_pairs(bad)


def test_quick_run_writes_per_seed_returns_blocks_and_verdict(tmp_path):
    result = sr.main(["--out", str(tmp_path), "--quick", "--pairs", "dqn:CartPole-v1"])
    js = json.loads((tmp_path / "suite_robustness.json").read_text())
    assert js["section"] == "suite_robustness" and js["quick"] and js["robust"] == result["robust"]
    (row,) = js["rows"]
    assert (row["agent"], row["env"], row["seeds"], row["block"]) == ("dqn", "CartPole-v1", 4, 4)
    assert row["budget"] == get_entry("dqn", "CartPole-v1").quick.total_timesteps
    assert len(row["per_seed"]) == 4 and row["target"] == 450.0 and row["block_floor"] == 400.0
    assert row["block_means"] == pytest.approx([np.mean(row["per_seed"])])
    assert row["robust"] == (row["mean_ok"] and row["blocks_ok"])


def test_committed_cpu_record_describes_the_current_configs_and_dqn_cartpole_is_robust():
    """The full-budget CPU record (16 seeds) was measured with the suite configs as they are
    now (a config change must come with a new record), its verdicts follow from its per-seed
    returns, and DQN on CartPole-v1 meets the criterion (mean >= 450, every 4 consecutive
    seeds >= 400; with b3aa542's lr 5e-4 the record's config differs and seeds 12-15 average
    437)."""
    js = json.loads(RECORD.read_text())
    assert not js["quick"]
    rows = {(r["agent"], r["env"]): r for r in js["rows"]}
    assert ("dqn", "CartPole-v1") in rows
    for pair, row in rows.items():
        entry = get_entry(*pair)
        assert row["budget"] == entry.budget and row["seeds"] == 16, pair
        assert row["config"] == suite_config(entry), pair
        verdict = sr.criterion(row["per_seed"], entry.target, row["block_floor"], row["block"])
        assert verdict["robust"] == row["robust"] and len(row["per_seed"]) == 16, pair
    assert rows[("dqn", "CartPole-v1")]["robust"]
    assert js["robust"] == all(r["robust"] for r in rows.values())
