"""jaxrl.workflow.runs: atomic writes, the tidy metrics table, CSV, summaries, run configs."""

import os

import numpy as np
import pytest

from jaxrl.workflow import runs
from jaxrl.workflow.runs import (
    MetricsLog,
    RunSpec,
    atomic_open,
    atomic_write,
    concat_columns,
    csv_rows,
    cumulative_diverged,
    diff_specs,
    final_scores,
    format_summary,
    load_config_file,
    read_csv,
    sort_rows,
    summarize,
    tidy_metrics,
    to_csv,
)


def test_atomic_write_failure_leaves_old_file(tmp_path):
    path = tmp_path / "f.txt"
    atomic_write(path, "old contents\n")
    with pytest.raises(RuntimeError), atomic_open(path) as f:
        f.write("half of the new")
        raise RuntimeError("crash mid-write")
    assert path.read_text() == "old contents\n"
    assert os.listdir(tmp_path) == ["f.txt"]  # the temporary file is gone


def test_atomic_write_failure_at_replace_leaves_old_file(tmp_path, monkeypatch):
    path = tmp_path / "f.bin"
    atomic_write(path, b"\x00old")

    def broken_replace(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(runs.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk gone"):
        atomic_write(path, b"new")
    assert path.read_bytes() == b"\x00old" and os.listdir(tmp_path) == ["f.bin"]
    monkeypatch.undo()
    atomic_write(path, b"new")
    assert path.read_bytes() == b"new"


def test_tidy_metrics_rows_by_hand():
    grid = {"lr": (0.1, 0.2)}
    # 2 configs x 2 seeds = 4 runs (config-major), 3 updates; rows are update-major.
    ret = np.arange(12, dtype=np.float32).reshape(4, 3)
    steps = np.tile(np.array([10, 20, 30]), (4, 1))
    cols = tidy_metrics(grid, 2, {"episode_return": ret, "env_steps": steps, "seed": ret})
    assert list(cols) == [
        "config",
        "lr",
        "seed",
        "update",
        "env_steps",
        "episode_return",
        "metric_seed",
    ]
    np.testing.assert_array_equal(cols["config"], [0, 0, 1, 1] * 3)
    np.testing.assert_array_equal(cols["lr"], [0.1, 0.1, 0.2, 0.2] * 3)
    np.testing.assert_array_equal(cols["seed"], [0, 1, 0, 1] * 3)
    np.testing.assert_array_equal(cols["update"], np.repeat([1, 2, 3], 4))
    np.testing.assert_array_equal(cols["env_steps"], np.repeat([10, 20, 30], 4))
    # Row for config 1, seed 0, update 2 is run 2's second value.
    row = (cols["config"] == 1) & (cols["seed"] == 0) & (cols["update"] == 2)
    assert cols["episode_return"][row] == ret[2, 1]
    with pytest.raises(ValueError, match="4 runs, expected 3 configs"):
        tidy_metrics({"lr": (1, 2, 3)}, 1, {"x": ret})
    # Blocks of updates concatenate to the whole table (how metrics.csv is appended).
    parts = [
        tidy_metrics(grid, 2, {"x": ret[:, :2]}, runs=np.arange(4)),
        tidy_metrics(grid, 2, {"x": ret[:, 2:]}, runs=np.arange(4), start=2),
    ]
    whole = tidy_metrics(grid, 2, {"x": ret})
    for k, v in concat_columns(parts).items():
        np.testing.assert_array_equal(v, whole[k], err_msg=k)
    assert to_csv(concat_columns(parts)) == to_csv(whole)


def test_tidy_metrics_ragged_groups_and_tuple_fields():
    # hidden_sizes is structural; its first point has 2 real updates, the second 3 (padded).
    grid = {"hidden_sizes": ((64, 64), (32,))}
    x = np.array([[1.0, 2.0, np.nan], [3.0, 4.0, 5.0]])
    cols = tidy_metrics(grid, 1, {"x": x}, num_updates=[2, 3])
    np.testing.assert_array_equal(cols["config"], [0, 1, 0, 1, 1])
    np.testing.assert_array_equal(cols["update"], [1, 1, 2, 2, 3])
    np.testing.assert_array_equal(cols["x"], [1, 3, 2, 4, 5])
    assert list(cols["hidden_sizes"]) == ["64x64", "32", "64x64", "32", "32"]
    # Final scores use each configuration's own last updates.
    _, scores = final_scores({**cols, "episode_return": cols["x"]}, fraction=0.4)
    np.testing.assert_allclose(scores[:, 0], [2.0, 5.0])


def test_cumulative_diverged_and_sort_rows():
    flag = np.array([[False, True, False], [False, False, False]])
    np.testing.assert_array_equal(
        cumulative_diverged(flag), [[False, True, True], [False, False, False]]
    )
    np.testing.assert_array_equal(
        cumulative_diverged(flag[:, 2:], before=np.array([True, False])), [[True], [False]]
    )
    cols = tidy_metrics({}, 2, {"x": np.arange(6.0).reshape(2, 3)})
    np.testing.assert_array_equal(sort_rows(cols)["x"], np.arange(6.0))


def test_summary_counts_every_seed_and_excludes_diverged():
    ret = np.array([[1.0] * 4, [3.0] * 4, [np.nan] * 4, [100.0] * 4])
    div = np.zeros((4, 4), bool)
    div[3, 2:] = True  # seed 3 diverged at update 3
    cols = tidy_metrics({}, 4, {"episode_return": ret, "diverged": div})
    (row,) = summarize(cols, (), fraction=0.5)
    assert row["num_seeds"] == 4 and row["finished"] == 2 and row["diverged"] == 1
    assert row["diverged_seeds"] == [3] and row["mean"] == pytest.approx(2.0)
    text = format_summary([row], (), "episode_return")
    assert "| 0 | 4 | 2 | 1 | 2 [" in text and "1 of 4 runs diverged" in text
    # The final evaluation: the last non-NaN eval_return of each run.
    ev = np.array([[np.nan, 5.0, np.nan, 7.0]] * 4)
    (row,) = summarize({**cols, "eval_return": ev.T.reshape(-1)}, (), fraction=0.5)
    assert row["eval"]["mean"] == pytest.approx(7.0) and row["eval"]["evaluated"] == 3


def test_file_mode_follows_the_umask(tmp_path):
    old = os.umask(0o077)
    try:
        atomic_write(tmp_path / "a", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a").stat().st_mode & 0o777 == 0o600
    old = os.umask(0o002)
    try:
        atomic_write(tmp_path / "b", "x")
        MetricsLog(tmp_path / "m.csv").append({"a": np.arange(2)})
    finally:
        os.umask(old)
    assert (tmp_path / "b").stat().st_mode & 0o777 == 0o664
    assert (tmp_path / "m.csv").stat().st_mode & 0o777 == 0o664


def test_metrics_log_appends_and_truncates(tmp_path):
    log = MetricsLog(tmp_path / "m.csv")
    n1 = log.append({"a": np.arange(2), "b": np.array([0.5, 1.5], np.float32)})
    n2 = log.append({"a": np.arange(2, 4), "b": np.array([2.5, 3.5], np.float32)})
    assert (tmp_path / "m.csv").read_text() == "a,b\n0,0.5\n1,1.5\n2,2.5\n3,3.5\n"
    with pytest.raises(ValueError, match="has columns"):
        log.append({"a": np.arange(1)})
    log.truncate(n1)
    assert log.size() == n1 < n2
    np.testing.assert_array_equal(read_csv(tmp_path / "m.csv")["a"], [0, 1])
    # Rows the caller already formatted are written as they are (the driver formats once).
    rows = {"a": np.arange(2, 4), "b": np.array([2.5, 3.5], np.float32)}
    assert log.append(rows, csv_rows(rows).encode()) == n2
    assert (tmp_path / "m.csv").read_text() == "a,b\n0,0.5\n1,1.5\n2,2.5\n3,3.5\n"


def test_csv_round_trip_is_exact(tmp_path):
    x = np.array([0.1, np.nan, -1.5e-8, 3.4028235e38], np.float32)
    cols = {"config": np.array([0, 0, 1, 1]), "lr": np.array([1e-3, 1e-3, 0.1, 0.1]), "x": x}
    text = to_csv(cols)
    assert text.splitlines()[:2] == ["config,lr,x", "0,0.001,0.1"]
    (tmp_path / "m.csv").write_text(text)
    back = read_csv(tmp_path / "m.csv")
    np.testing.assert_array_equal(back["x"].astype(np.float32), x)
    np.testing.assert_array_equal(back["lr"], cols["lr"])


def test_final_scores_and_summary_by_hand():
    # One config, 2 seeds, 10 updates: the last 10% is update 10. Seed 1 has NaN there,
    # so use fraction 0.2 (updates 9, 10).
    ret = np.array([[0.0] * 8 + [1.0, 3.0], [0.0] * 8 + [5.0, np.nan]])
    cols = tidy_metrics({}, 2, {"episode_return": ret, "env_steps": np.ones((2, 10))})
    configs, scores = final_scores(cols, fraction=0.2)
    np.testing.assert_array_equal(configs, [0])
    np.testing.assert_allclose(scores, [[2.0, 5.0]])
    (row,) = summarize(cols, (), fraction=0.2)
    assert row["mean"] == pytest.approx(3.5) and row["num_seeds"] == 2
    assert row["ci_low"] <= 3.5 <= row["ci_high"]
    # IQM of 8 seeds with an outlier keeps the middle half.
    ret8 = np.array([1, 2, 3, 4, 5, 6, 7, 1000.0])[:, None]
    (row8,) = summarize(tidy_metrics({}, 8, {"episode_return": ret8}), (), fraction=1.0)
    assert row8["iqm"] == pytest.approx(4.5) and row8["iqm_ci_low"] <= 4.5 <= row8["iqm_ci_high"]


def test_spec_yaml_fingerprint_and_diff(tmp_path):
    spec = RunSpec("ppo", "CartPole-v1", grid={"lr": (1e-3, 1e-4)}, config={"h": (64, 64)})
    path = tmp_path / "config.yaml"
    path.write_text(spec.to_yaml())
    data = load_config_file(path)
    assert data["grid"] == {"lr": [1e-3, 1e-4]} and data["config"] == {"h": [64, 64]}
    again = RunSpec(**{**data, "grid": {"lr": (1e-3, 1e-4)}, "config": {"h": (64, 64)}})
    assert again.fingerprint() == spec.fingerprint()
    other = RunSpec("ppo", "CartPole-v1", grid={"lr": (1e-3,)}, config={"h": (64, 64)})
    assert other.fingerprint() != spec.fingerprint()
    assert diff_specs(spec.to_dict(), {**spec.to_dict(), "config": {}}) == [
        "config.h: [64, 64] != '<missing>'"
    ]


def test_config_file_formats_and_errors(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('algo = "dqn"\nnum_seeds = 4\n[config]\nlearning_rate = 1e-3\n')
    assert load_config_file(toml) == {
        "algo": "dqn",
        "num_seeds": 4,
        "config": {"learning_rate": 1e-3},
    }
    bad = tmp_path / "bad.yaml"
    for text, needle in [
        ("- 1\n- 2\n", "must hold a mapping"),
        ("algo: x\nextra: 1\n", "unknown key(s) 'extra'"),
        ("grid: 3\n", "'grid' must be a mapping"),
    ]:
        bad.write_text(text)
        with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
            load_config_file(bad)
    with pytest.raises(ValueError, match="does not exist"):
        load_config_file(tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    "updates, expected",
    [(100, 5), (97, 5), (60, 3), (1, 1), (21, 3), (40, 2)],
)
def test_auto_segment_length_divides_the_run_where_it_can(updates, expected):
    """About 20 segments; a divisor within 2x of ceil(u / 20) leaves no shorter last
    segment (one program fewer to compile). 97 is prime: ceil(97 / 20) = 5, remainder 2."""
    from jaxrl.workflow.build import auto_segment_updates

    k = auto_segment_updates(updates)
    assert k == expected
    if updates % k:
        assert not any(
            updates % d == 0 for d in range(-(-updates // 20), 2 * -(-updates // 20) + 1)
        )
