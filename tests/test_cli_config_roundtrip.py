"""A learner's config through the command line and back: every field of the config class
reaches the run spec with the flag values applied, and the ``config.yaml`` a run writes
rebuilds the same config (``--config`` and ``--resume`` both read it).

Regression: ``config_to_dict`` once lost its ``return`` (the spec's config became ``None``)
and no test noticed.
"""

from __future__ import annotations

import json

import pytest

from jaxrl.algorithms import get_algorithm
from jaxrl.cli import main
from jaxrl.cli.args import parse_train
from jaxrl.workflow.coercion import config_fields, config_from_dict
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.runs import plain

# (algo, flags, the config values those flags set)
CASES = {
    "ppo": (
        [
            "--num-envs",
            "2",
            "--learning-rate",
            "3e-4",
            "--hidden-sizes",
            "32",
            "16",
            "--no-anneal-lr",
            "--activation",
            "relu",
            "--total-timesteps",
            "1e4",
        ],
        {
            "num_envs": 2,
            "learning_rate": 3e-4,
            "hidden_sizes": (32, 16),
            "anneal_lr": False,
            "activation": "relu",
            "total_timesteps": 10_000,
        },
    ),
    "dqn": (
        [
            "--batch-size",
            "32",
            "--double-dqn",
            "--max-grad-norm",
            "10",
            "--loss",
            "huber",
            "--start-e",
            "0.5",
        ],
        {
            "batch_size": 32,
            "double_dqn": True,
            "max_grad_norm": 10.0,
            "loss": "huber",
            "start_e": 0.5,
        },
    ),
}


@pytest.mark.parametrize("algo", sorted(CASES))
def test_spec_config_holds_every_field_with_the_flags_applied(algo, tmp_path):
    flags, expected = CASES[algo]
    argv = ["--algo", algo, "--env", "CartPole-v1", "--run-dir", str(tmp_path), *flags]
    req = parse_train(argv)
    cls = get_algorithm(algo).config_cls
    assert type(req.config) is cls
    stored = req.spec.config
    assert isinstance(stored, dict), f"spec.config is {stored!r}"
    assert list(stored) == list(config_fields(cls))  # every field, in declaration order
    defaults = cls()
    for name in config_fields(cls):
        want = expected.get(name, getattr(defaults, name))
        assert getattr(req.config, name) == want, name
        assert stored[name] == plain(want), name
    for name in expected:  # the flags differ from the defaults, so they were applied
        assert getattr(defaults, name) != expected[name], name
    assert config_from_dict(cls, stored, "spec") == req.config
    assert req.spec.to_dict()["config"] == stored


def test_config_yaml_of_a_run_round_trips(tmp_path):
    run_dir = tmp_path / "run"
    flags = [
        "--algo",
        "tabular",
        "--env",
        "cliff_walking",
        "--num-episodes",
        "2",
        "--max-episode-steps",
        "50",
        "--alpha",
        "0.3",
        "--epsilon",
        "0.2",
        "--algorithm",
        "sarsa",
        "--num-seeds",
        "2",
    ]
    run = ["--no-compile-cache", "--no-progress", "--no-plots", "--no-save-final"]
    req = parse_train([*flags, "--run-dir", str(run_dir)])
    assert (req.config.alpha, req.config.epsilon, req.config.algorithm) == (0.3, 0.2, "sarsa")

    assert main(["train", *flags, *run, "--run-dir", str(run_dir)]) == 0

    on_disk = RunDir(run_dir).read_spec()
    assert on_disk["config"] == req.spec.config
    cls = get_algorithm("tabular").config_cls
    assert list(on_disk["config"]) == list(config_fields(cls))
    assert config_from_dict(cls, on_disk["config"], "config.yaml") == req.config
    again = parse_train(["--config", str(RunDir(run_dir).config), "--run-dir", str(tmp_path / "b")])
    assert again.config == req.config and again.spec.config == req.spec.config
    resumed = parse_train(["--resume", str(run_dir)])
    assert resumed.config == req.config
    summary = json.loads(RunDir(run_dir).summary.read_text())
    assert resumed.spec.fingerprint() == summary["fingerprint"]  # the spec the run ran
