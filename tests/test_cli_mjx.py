"""Every MJX environment trains end to end through the command line: ``jaxrl train`` (with
in-program evaluation), ``--resume``, ``jaxrl eval`` and :func:`jaxrl.load_policy`.

MJX carries hold arrays of zero size (``Data.act`` is ``[..., 0]`` for a model without
actuator states), which orbax cannot store; checkpoints and final carries keep them
(``jaxrl.workflow.checkpoint``). Hopper runs the whole path in the default suite: a run stopped
after two of its four segments is resumed from its checkpoint and completed. (That a resumed
run equals the uninterrupted one bit for bit is tested on cheap learners in test_cli.py.) The
other four environments train, evaluate and load once each; on the CPU each
compiles for 30 s to minutes, so they are ``heavy`` there (``make test-all``) and run by
default on an accelerator.
"""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import jaxrl
from jaxrl.cli import main
from tests.jax_config import compile_options, suite_backend
from tests.test_cli import metrics

pytestmark = [
    pytest.mark.filterwarnings("ignore::DeprecationWarning:brax"),
    pytest.mark.filterwarnings("ignore:.*(DISPLAY|GLFW)"),
]

# A tiny PPO budget: 4 updates of 8 envs x 32 steps, each update one segment (a checkpoint).
# Episodes are truncated at 50 steps, so that every run finishes training episodes (also on
# HalfCheetah, which never terminates) and an evaluation is 50 steps, not 1,000.
TINY = [
    "--algo",
    "ppo",
    "--num-seeds",
    "2",
    "--total-timesteps",
    "1024",
    "--num-envs",
    "8",
    "--unroll-length",
    "32",
    "--segment-updates",
    "1",
    "--eval-every",
    "2",
    "--eval-episodes",
    "2",
    "--env-kwargs",
    "max_steps=50",
    "--no-progress",
    "--no-plots",
]
# On the CPU, MJX's nested scans compile in about 2/3 of the time without loop-invariant code
# motion (a generic HLO pass: the programs compute the same).
FAST = {"xla_disable_hlo_passes": "while-loop-invariant-code-motion"}
HEAVY_ON_CPU = [pytest.mark.heavy] if suite_backend() == "cpu" else []


def _train(env: str, run_dir, *extra) -> None:
    assert main(["train", *TINY, "--env", env, "--run-dir", str(run_dir), *extra]) == 0


def _check_outputs(run_dir, env: str) -> None:
    """A complete run directory: summary with the final evaluation, eval, load_policy."""
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["complete"] and summary["diverged_runs"] == 0 and summary["num_runs"] == 2
    (config,) = summary["configs"]
    assert config["finished"] == 2 and np.isfinite(config["mean"])
    assert config["eval"]["evaluated"] == 2 and np.isfinite(config["eval"]["mean"])
    assert (run_dir / "final" / "chunk_0000").is_dir()
    assert main(["eval", str(run_dir), "--episodes", "2"]) == 0
    evaluated = json.loads((run_dir / "eval.json").read_text())
    assert "configs" in evaluated and np.isfinite(evaluated["configs"][0]["mean"])
    policy = jaxrl.load_policy(run_dir, run=1)
    import envs

    e, params = envs.make(env, max_steps=50)
    obs, _ = e.reset(jax.random.key(0), params)
    action = np.asarray(policy(obs))
    assert action.shape == e.action_space(params).shape and np.all(np.isfinite(action))
    assert np.all(np.abs(action) <= 1.0)  # brax's action range


def test_hopper_train_stop_resume_eval_load(tmp_path):
    run_dir = tmp_path / "hopper"
    with compile_options(FAST if jax.default_backend() == "cpu" else {}):
        _train("hopper", run_dir, "--stop-after", "2")
        assert not (run_dir / "summary.json").exists()  # stopped: not finished
        before = metrics(run_dir)
        assert sorted(set(before["update"].tolist())) == [1, 2]
        assert main(["train", "--resume", str(run_dir), "--no-progress"]) == 0
        after = metrics(run_dir)
        np.testing.assert_array_equal(after["update"], np.tile(np.arange(1, 5), 2))
        done = after["update"] <= 2  # the rows written before the stop are kept as they were
        for name, column in before.items():  # (read from metrics.csv before, .npz after)
            expected = np.asarray(column).astype(after[name].dtype)
            np.testing.assert_array_equal(after[name][done], expected, err_msg=name)
        _check_outputs(run_dir, "hopper")


@pytest.mark.parametrize(
    "env",
    [pytest.param(e, marks=HEAVY_ON_CPU) for e in ("ant", "halfcheetah", "walker2d", "humanoid")],
)
def test_mjx_env_trains_evaluates_and_loads(tmp_path, env):
    with compile_options(FAST if jax.default_backend() == "cpu" else {}):
        _train(env, tmp_path / env)
        _check_outputs(tmp_path / env, env)
