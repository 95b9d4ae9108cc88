"""`jaxrl sweep` over structural fields: one program per group, ragged update counts, chunks,
resume, and each grid point equal to the same point run alone.

Exactness: the toy learner (scalar arithmetic) is bit for bit; a deep-RL learner under
``vmap`` agrees with its run alone to about 1e-6 (matmuls over a batch of runs may reduce in
another order), so A2C is compared within that tolerance.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxrl.cli import main
from jaxrl.cli.grid import parse_grid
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
GRID = [
    "--grid",
    "num_updates=6,12",
    "--grid",
    "rate=0.1,0.9",
    "--num-seeds",
    "2",
    "--segment-updates",
    "4",
    "--chunk-size",
    "2",
]


def table(d) -> dict[str, np.ndarray]:
    return sort_rows(RunDir(d).read_metrics())


def rows(m, **where) -> np.ndarray:
    sel = np.ones(len(m["config"]), bool)
    for k, v in where.items():
        sel &= np.isclose(m[k], v)
    return sel


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("structural") / "run"
    assert main(["sweep", *TOY, *GRID, "--run-dir", str(d)]) == 0
    return d


def test_ragged_groups_each_point_equals_it_alone(sweep, tmp_path):
    m = table(sweep)
    s = json.loads((sweep / "summary.json").read_text())
    assert s["group_num_updates"] == [6, 12] and s["num_chunks"] == 4
    # Only real updates have rows: 2 points x 2 seeds x 6, then x 12.
    assert len(m["update"]) == 2 * 2 * 6 + 2 * 2 * 12
    assert m["update"][m["num_updates"] == 6].max() == 6
    for n in (6, 12):
        for rate in (0.1, 0.9):
            d = tmp_path / f"alone-{n}-{rate}"
            args = ["--num-updates", n, "--grid", f"rate={rate}", "--num-seeds", 2]
            assert main(["train", *TOY, *map(str, args), "--run-dir", str(d)]) == 0
            alone, sel = table(d), rows(m, num_updates=n, rate=rate)
            for k in ("seed", "update", "env_steps", "episode_return", "loss"):
                np.testing.assert_array_equal(m[k][sel], alone[k], err_msg=f"{n} {rate} {k}")
    assert [c["num_updates"] for c in s["configs"]] == [6, 6, 12, 12]


def test_stop_and_resume_across_groups(sweep, tmp_path):
    d = tmp_path / "run"
    assert main(["sweep", *TOY, *GRID, "--run-dir", str(d), "--stop-after", "5"]) == 0
    part = (d / "metrics.csv").read_bytes()
    full = (sweep / "metrics.csv").read_bytes()
    assert full.startswith(part) and len(part) < len(full)
    # (--no-compile-cache again: config.yaml does not record it, and once a run turns JAX's
    # persistent cache on it stays on for the rest of the process)
    assert main(["train", "--resume", str(d), "--no-progress", "--no-compile-cache"]) == 0
    assert (d / "metrics.csv").read_bytes() == full
    steps = sorted(int(p.name) for p in (d / "checkpoints").iterdir() if p.name.isdigit())
    assert steps[-1] == 2 * 6 + 2 * 12  # unique steps across chunks of both groups


def test_tuple_fields_in_the_grid():
    from jaxrl.agents.ppo import PPOConfig

    grid = parse_grid(["hidden_sizes=64x64,32", "num_envs=4,8"], {}, PPOConfig())
    assert grid == {"hidden_sizes": ((64, 64), (32,)), "num_envs": (4, 8)}
    assert parse_grid([], {"hidden_sizes": [[16, 16]]}, PPOConfig()) == {
        "hidden_sizes": ((16, 16),)
    }
    with pytest.raises(ValueError, match="--grid hidden_sizes: '6a' is not a number"):
        parse_grid(["hidden_sizes=64x6a"], {}, PPOConfig())


@pytest.mark.slow
def test_a2c_structural_and_numeric_grid_equals_points_alone(tmp_path):
    """num_envs=4,8 x learning_rate=1e-3,3e-4, 2 seeds: each point's metrics equal the same
    point of a `train` run with only the numeric grid (one program per num_envs, as the sweep
    compiles one per group) to 1e-5 (vmapped matmuls: about 1e-6 apart). That a numeric grid
    point equals the point run alone is test_sweep_learners'
    test_structural_and_numeric_grid_equals_each_point_alone."""
    a2c = [
        "--algo",
        "a2c",
        "--env",
        "CartPole-v1",
        "--no-compile-cache",
        "--no-progress",
        "--no-plots",
        "--total-timesteps",
        "256",
        "--unroll-length",
        "8",
        "--hidden-sizes",
        "8",
        "--num-seeds",
        "2",
        "--fused",
        "--no-save-final",
    ]  # one program each; the final carries are not compared
    d = tmp_path / "sweep"
    grid = ["--grid", "num_envs=4,8", "--grid", "learning_rate=1e-3,3e-4"]
    assert main(["sweep", *a2c, *grid, "--run-dir", str(d)]) == 0
    m = table(d)
    assert set(np.unique(m["num_envs"])) == {4, 8}
    for n in (4, 8):
        alone_dir = tmp_path / f"{n}"
        args = [*a2c, "--num-envs", str(n), "--grid", "learning_rate=1e-3,3e-4"]
        assert main(["train", *args, "--run-dir", str(alone_dir)]) == 0
        numeric = table(alone_dir)
        for lr in (1e-3, 3e-4):
            alone = {k: v[rows(numeric, learning_rate=lr)] for k, v in numeric.items()}
            sel = rows(m, num_envs=n, learning_rate=lr)
            assert sel.sum() == len(alone["update"]) == 2 * 256 // (8 * n)
            for k in alone:
                if k in ("config", "num_envs", "learning_rate"):
                    continue
                np.testing.assert_allclose(
                    m[k][sel].astype(float),
                    alone[k].astype(float),
                    rtol=1e-5,
                    atol=1e-5,
                    err_msg=f"num_envs={n} lr={lr} {k}",
                )
