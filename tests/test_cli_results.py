"""What `jaxrl train` reports: diverged runs excluded and flagged (exit 3), every seed counted,
greedy evaluation inside the program, `jaxrl eval` and `jaxrl.load_policy`.

The toy learner of ``tests/test_cli.py`` (``--growth 1e30`` overflows within two updates)
runs in-process; one test runs the real PPO on CartPole with a diverging learning rate.
"""

from __future__ import annotations

import json
import math

import jax
import numpy as np
import pytest

import jaxrl
from jaxrl.cli import main
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.runs import sort_rows

TOY = [
    "--algo",
    "tests.test_cli",
    "--env",
    "chain",
    "--no-compile-cache",
    "--no-progress",
    "--no-plots",
]


def train(*args, expect: int = 0) -> None:
    assert main(["train", *TOY, *map(str, args)]) == expect


@pytest.fixture(scope="module")
def diverged(tmp_path_factory):
    """growth 1 vs 1e30 (which overflows), 3 seeds; exits 3."""
    d = tmp_path_factory.mktemp("div") / "run"
    train(
        "--grid",
        "growth=1,1e30",
        "--num-seeds",
        3,
        "--segment-updates",
        4,
        "--plots",
        "--run-dir",
        d,
        expect=3,
    )
    return d


def test_diverged_runs_are_flagged_and_excluded(diverged, capsys):
    m = sort_rows(RunDir(diverged).read_metrics())
    flag = m["diverged"].astype(bool)
    assert not flag[m["config"] == 0].any()
    bad = flag[m["config"] == 1].reshape(3, 12)  # [seeds, updates]
    assert bad.all()  # the loss x * x overflows at update 1
    s = json.loads((diverged / "summary.json").read_text())
    assert s["diverged_runs"] == 3
    ok, div = s["configs"]
    assert ok["diverged"] == 0 and ok["finished"] == 3 and math.isfinite(ok["mean"])
    assert div["diverged"] == 3 and div["diverged_seeds"] == [0, 1, 2]
    assert div["num_seeds"] == 3 and div["finished"] == 0 and math.isnan(div["mean"])
    assert (diverged / "plots" / "learning_curves.png").is_file()
    # The plots leave them out too.
    from jaxrl.workflow.plotting import without_diverged

    kept, counts = without_diverged(RunDir(diverged).read_metrics())
    assert counts == {1: 3} and set(kept["config"]) == {0}


def test_divergence_warning_and_exit_status(tmp_path, capsys):
    args = ["--growth", "1e30", "--num-seeds", 2, "--run-dir", tmp_path / "a"]
    train(*args, expect=3)
    out, err = capsys.readouterr()
    assert "2 of 2 runs diverged" in err and "Exit status 3" in err
    assert "2 of 2 runs diverged (non-finite loss or parameters): excluded." in out
    train(*args[:-1], tmp_path / "b", "--allow-divergence")
    assert "2 of 2 runs diverged" in capsys.readouterr().err


@pytest.mark.slow
def test_ppo_with_a_diverging_learning_rate(tmp_path, capsys):
    """The real learner: inf is rejected before anything runs; 1e30 diverges (exit 3)."""
    ppo = [
        "--algo",
        "ppo",
        "--env",
        "CartPole-v1",
        "--no-compile-cache",
        "--no-progress",
        "--no-plots",
        "--total-timesteps",
        "256",
        "--unroll-length",
        "16",
        "--num-minibatches",
        "1",
        "--update-epochs",
        "1",
        "--hidden-sizes",
        "8",
        "--num-seeds",
        "2",
        "--fused",
    ]
    assert main(["train", *ppo, "--learning-rate", "inf", "--run-dir", str(tmp_path / "i")]) == 2
    assert "learning_rate" in capsys.readouterr().err
    assert not (tmp_path / "i").exists()
    d = tmp_path / "d"
    args = [*ppo, "--grid", "learning_rate=1e-3,1e30", "--run-dir", str(d)]
    assert main(["train", *args]) == 3
    out, err = capsys.readouterr()
    s = json.loads((d / "summary.json").read_text())
    assert [c["diverged"] for c in s["configs"]] == [0, 2]
    assert "2 of 4 runs diverged" in err and math.isnan(s["configs"][1]["mean"])


def test_all_seeds_are_counted_and_finished_is_its_own_column():
    """Seeds that finish no episode in the final window are counted, and listed apart."""
    from jaxrl.workflow.runs import summarize, tidy_metrics

    ret = np.array([[np.nan] * 10, [1.0] * 10, [np.nan] * 9 + [2.0]])
    cols = tidy_metrics({}, 3, {"episode_return": ret, "env_steps": np.ones((3, 10))})
    (row,) = summarize(cols, ())
    assert row["num_seeds"] == 3 and row["finished"] == 2 and row["mean"] == pytest.approx(1.5)
    cols = tidy_metrics({}, 2, {"episode_return": np.full((2, 10), np.nan)})
    (row,) = summarize(cols, ())
    assert row["num_seeds"] == 2 and row["finished"] == 0 and math.isnan(row["mean"])


@pytest.mark.heavy
def test_ppo_on_cliff_walking_reports_every_seed(tmp_path, capsys):
    """PPO never finishes a cliff-walking episode within this budget: all seeds are listed,
    none finished (the table said `| 0 | 0 | nan |` before).

    heavy (`make test-all`): the default tier proves the same on the summary itself,
    test_all_seeds_are_counted_and_finished_is_its_own_column above (seeds without a finished
    episode counted, `finished` apart) and test_runs.py's
    test_summary_counts_every_seed_and_excludes_diverged (the printed table's columns)."""
    args = [
        "--algo",
        "ppo",
        "--env",
        "cliff_walking",
        "--no-compile-cache",
        "--no-progress",
        "--no-plots",
        "--total-timesteps",
        "128",
        "--unroll-length",
        "16",
        "--num-envs",
        "2",
        "--num-minibatches",
        "1",
        "--update-epochs",
        "1",
        "--hidden-sizes",
        "8",
        "--num-seeds",
        "3",
        "--fused",
        "--run-dir",
        str(tmp_path / "r"),
    ]
    assert main(["train", *args]) == 0
    (row,) = json.loads((tmp_path / "r" / "summary.json").read_text())["configs"]
    assert row["num_seeds"] == 3 and row["finished"] < 3
    assert "| 0 | 3 | " in capsys.readouterr().out


# -- evaluation ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    d = tmp_path_factory.mktemp("eval") / "run"
    train(
        "--grid",
        "rate=0.1,0.9",
        "--num-seeds",
        2,
        "--segment-updates",
        5,
        "--eval-every",
        4,
        "--eval-episodes",
        3,
        "--run-dir",
        d,
    )
    return d


def test_greedy_evaluation_inside_the_program(evaluated, capsys):
    m = sort_rows(RunDir(evaluated).read_metrics())
    ev = m["eval_return"].reshape(4, 12)  # [runs, updates]
    due = np.zeros(12, bool)
    due[[3, 7, 11]] = True  # updates 4, 8 and the last (12)
    assert np.isfinite(ev[:, due]).all() and np.isnan(ev[:, ~due]).all()
    s = json.loads((evaluated / "summary.json").read_text())
    assert s["eval_every"] == 4 and s["eval_episodes"] == 3
    for c, row in enumerate(s["configs"]):
        want = ev[2 * c : 2 * c + 2, -1].mean()  # the final evaluation, mean over seeds
        assert row["eval"]["mean"] == pytest.approx(want) and row["eval"]["evaluated"] == 2
        assert row["eval"]["ci_low"] <= row["eval"]["mean"] <= row["eval"]["ci_high"]
    # Training itself is unchanged by the evaluation (same episode returns as without).
    d = evaluated.parent / "plain"
    train("--grid", "rate=0.1,0.9", "--num-seeds", 2, "--segment-updates", 5, "--run-dir", d)
    plain = sort_rows(RunDir(d).read_metrics())
    np.testing.assert_array_equal(plain["episode_return"], m["episode_return"])


def test_jaxrl_eval_and_load_policy(evaluated, capsys):
    capsys.readouterr()
    assert main(["eval", str(evaluated), "--episodes", "4"]) == 0
    out = capsys.readouterr().out
    assert "greedy policy, 4 episodes per run" in out and "| 1 | 0.9 | 2 |" in out
    e = json.loads((evaluated / "eval.json").read_text())
    assert e["source"] == "final" and len(e["runs"]) == 4 and len(e["configs"]) == 2
    # load_policy: the greedy toy policy acts on the run's final x.
    from jaxrl.workflow.checkpoint import load_tree

    final = load_tree(evaluated / "final" / "chunk_0000")
    for run in (0, 3):
        policy = jaxrl.load_policy(evaluated, run=run)
        x = np.asarray(final["train"]["x"])[run]
        assert int(policy(np.int32(0))) == int(x > 0)
        assert policy(np.int32(0), jax.random.key(1)).dtype == np.int32  # exploring
    with pytest.raises(ValueError, match="run must be in"):
        jaxrl.load_policy(evaluated, run=4)
    # A checkpoint instead of the final parameters.
    step = max(int(p.name) for p in (evaluated / "checkpoints").iterdir() if p.name.isdigit())
    assert main(["eval", str(evaluated), "--checkpoint", str(step), "--episodes", "2"]) == 0
    assert json.loads((evaluated / "eval.json").read_text())["source"] == f"checkpoint {step}"
