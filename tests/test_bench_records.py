"""The records behind docs/testing.md: a test-suite run (``experiments.bench.test_run``) and
run-to-run reproducibility on a device (``experiments.bench.determinism``)."""

from __future__ import annotations

import json

import jax
import pytest

from experiments.bench import determinism, test_run


def test_summary_line_is_parsed_whatever_the_outcomes():
    log = "....\n= 7 failed, 887 passed, 6 skipped, 8 errors in 165.14s (0:02:45) =\nrc=2\n"
    got = test_run.parse_summary(log)
    assert (got["passed"], got["failed"], got["skipped"], got["errors"]) == (887, 7, 6, 8)
    assert got["pytest_s"] == 165.14 and got["deselected"] == 0
    same_counts = test_run.parse_summary("4 passed, 4 skipped, 1 error in 3.5s")
    assert (same_counts["passed"], same_counts["skipped"], same_counts["errors"]) == (4, 4, 1)
    with pytest.raises(ValueError, match="no pytest summary"):
        test_run.parse_summary("collected 0 items\n")


def test_test_run_record_names_device_command_and_counts(tmp_path):
    log = tmp_path / "log.txt"
    log.write_text("821 passed, 4 skipped in 385.20s (0:06:25)\n")
    args = ["--log", str(log), "--wall-s", "410", "--ran", "make test", "--out", str(tmp_path)]
    test_run.main(args)
    js = json.loads((tmp_path / "test_run.json").read_text())
    (row,) = js["rows"]
    assert row == {"ran": "make test", "passed": 821, "failed": 0, "errors": 0, "skipped": 4,
                   "deselected": 0, "xfailed": 0, "xpassed": 0, "pytest_s": 385.2,
                   "wall_s": 410.0}  # fmt: skip
    assert js["device"] and js["jax"] and js["date"]
    assert "--wall-s 410 --ran 'make test'" in js["command"]  # this process's own argv


def test_determinism_child_compares_repeats_bit_for_bit():
    """One tiny workload in this process: two runs of one compiled program on this device."""
    row = determinism._child("ppo_cartpole", repeats=1, quick=True)
    assert row["repeats"] == 2 and row["seeds"] == 2 and row["median_s"] > 0
    if jax.default_backend() == "cpu":  # XLA:CPU is deterministic
        assert row["bit_for_bit"] and row["max_abs_diff"] == 0.0
