"""Your own environment and learner: the worked examples of docs/envs.md ("Add your own
environment") and docs/agents.md ("Add your own learner") trained by `jaxrl train` in a
process of its own, exactly as the pages write the module and the command; their
registration blocks resolved by the command line's parser; ``envs.register``,
``envs.make("module:attr")``, ``jaxrl.algorithms.register`` and ``get_algorithm`` on bad
input."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import envs
import envs.registry
import jaxrl.algorithms
from jaxrl.algorithms import get_algorithm
from jaxrl.cli import main

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent  # where the `jaxrl` command is installed


def _blocks(page: str, heading: str) -> list[tuple[str, str]]:
    """``(language, code)`` of the fenced blocks under ``## heading`` of ``docs/page``."""
    text = (ROOT / "docs" / page).read_text()
    section = text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^```(\w+)\n(.*?)^```", section, re.S | re.M)


def _example(page: str, heading: str, module: str, folder: Path) -> list[tuple[str, str]]:
    """Write the section's first block as ``folder/module.py``; the section's blocks."""
    blocks = _blocks(page, heading)
    assert [lang for lang, _ in blocks] == ["python", "bash", "python"]
    (folder / f"{module}.py").write_text(blocks[0][1])
    return blocks


def _run_bash(command: str, folder: Path) -> dict:
    """Run a page's command in ``folder`` (its own compilation cache); the run's summary."""
    (run_dir,) = re.findall(r"--run-dir (\S+)", command)
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}
    env["JAXRL_CACHE_DIR"] = str(folder / "cache")
    env.pop("PYTHONPATH", None)
    out = subprocess.run(
        ["bash", "-c", command], cwd=folder, env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads((folder / run_dir / "summary.json").read_text())


def test_own_environment_trains_from_the_command_line(tmp_path):
    _, (_, command), _ = _example("envs.md", "Add your own environment", "my_envs", tmp_path)
    assert "--env my_envs:make_corridor" in command
    summary = _run_bash(command, tmp_path)
    assert summary["complete"] and summary["env"] == "my_envs:make_corridor"
    (row,) = summary["configs"]
    # Six cells: the shortest episode earns -5; a random walk needs about 25 steps.
    assert row["finished"] == 2 and -8.0 < row["mean"] <= -5.0


def test_own_learner_trains_from_the_command_line(tmp_path):
    _, (_, command), _ = _example("agents.md", "Add your own learner", "my_learner", tmp_path)
    assert "--algo my_learner" in command
    summary = _run_bash(command, tmp_path)
    assert summary["complete"] and summary["algo"] == "my_learner"
    (row,) = summary["configs"]
    # The greedy policy walks beside the cliff (-13) or at least around it (-17 on the safe
    # path); an untrained one falls in or wanders (hundreds).
    assert row["eval"]["evaluated"] == 2 and row["eval"]["mean"] >= -17.0


def test_registration_blocks_resolve_through_the_command_line(tmp_path, monkeypatch):
    """The pages' ``register`` blocks, with ``jaxrl.cli.main`` parsing instead of training."""
    env_block = _example("envs.md", "Add your own environment", "my_envs", tmp_path)[2][1]
    algo_block = _example("agents.md", "Add your own learner", "my_learner", tmp_path)[2][1]
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(envs.registry, "_REGISTRY", dict(envs.registry._REGISTRY))
    monkeypatch.setattr(jaxrl.algorithms, "_REGISTERED", {})
    from jaxrl.cli.args import parse_train

    parsed = []
    monkeypatch.setattr(jaxrl.cli, "main", lambda argv: parsed.append(parse_train(argv[1:])))
    exec(compile(env_block, "envs.md", "exec"), {})
    exec(compile(algo_block, "agents.md", "exec"), {})
    by_env, by_algo = parsed
    assert type(envs.make(by_env.spec.env, length=6)[0]).__name__ == "Corridor"
    assert by_env.spec.config["gamma"] == 0.9
    assert type(by_algo.config).__name__ == "BatchQConfig" and by_algo.config.num_envs == 8
    assert "batch_q" in jaxrl.algorithms.algorithm_names()
    assert "Corridor-v0" in envs.registered_names()


def _factory(**kwargs):
    return envs.make("CartPole-v1")[0]


def test_env_registration_and_paths_refuse_bad_input(monkeypatch):
    monkeypatch.setattr(envs.registry, "_REGISTRY", dict(envs.registry._REGISTRY))
    envs.register("Mine-v0", _factory)
    envs.register("Mine-v0", _factory)  # the same factory again: nothing happens
    assert envs.make("Mine-v0")[0].name == "CartPole-v1"
    with pytest.raises(ValueError, match="already registered"):
        envs.register("Mine-v0", lambda: None)
    with pytest.raises(ValueError, match="already registered"):
        envs.register("CartPole-v1", _factory)
    with pytest.raises(ValueError, match="callable or 'module:attr'"):
        envs.register("Mine-v1", 3)
    with pytest.raises(ValueError, match="'module:attr'"):
        envs.register("Mine-v1", "no_colon")
    with pytest.raises(ValueError, match="without ':'"):
        envs.register("a:b", _factory)
    envs.register("Lazy-v0", f"{__name__}:_factory")
    assert envs.make("Lazy-v0")[0].name == "CartPole-v1"
    assert envs.make(f"{__name__}:_factory")[0].name == "CartPole-v1"
    with pytest.raises(ValueError, match="cannot import it"):
        envs.make("no_such_module_xyz:make")
    with pytest.raises(ValueError, match="cannot import it"):
        envs.make("envs:no_such_factory")
    with pytest.raises(ValueError, match="not an Environment"):
        envs.make("os:getcwd")
    with pytest.raises(ValueError, match="Add your own environment"):
        envs.make("Mine-v9")


def test_learner_registration_and_paths_refuse_bad_input(monkeypatch):
    monkeypatch.setattr(jaxrl.algorithms, "_REGISTERED", {})
    ppo = get_algorithm("ppo")
    algo = jaxrl.algorithms.register("mine", ppo.config_cls, ppo.make_train, ppo.make_policy)
    assert get_algorithm("mine") is algo and algo.module is ppo.module
    with pytest.raises(ValueError, match="already registered"):
        jaxrl.algorithms.register("ppo", ppo.config_cls, ppo.make_train)
    with pytest.raises(ValueError, match="already registered"):
        jaxrl.algorithms.register("mine", ppo.config_cls, get_algorithm("a2c").make_train)
    with pytest.raises(ValueError, match="must be a dataclass"):
        jaxrl.algorithms.register("other", dict, ppo.make_train)
    with pytest.raises(ValueError, match="make_train must be callable"):
        jaxrl.algorithms.register("other", ppo.config_cls, None)
    assert get_algorithm("jaxrl.agents.dqn").config_cls.__name__ == "DQNConfig"
    with pytest.raises(ValueError, match="exactly one \\*Config dataclass"):
        get_algorithm("json")
    with pytest.raises(ValueError, match="cannot import it"):
        get_algorithm("no_such_package_xyz.learner")
    with pytest.raises(ValueError, match="Unknown algorithm 'no_such_learner_xyz'"):
        get_algorithm("no_such_learner_xyz")


def test_cli_names_a_bad_env_or_learner_path_without_a_traceback(capsys, tmp_path):
    argv = ["train", "--algo", "no_such_package_xyz.learner", "--env", "CartPole-v1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--algo 'no_such_package_xyz.learner': cannot import it" in err
    assert "Traceback" not in err
    argv = ["train", "--algo", "tabular", "--env", "no_such_module_xyz:make_env"]
    assert main([*argv, "--run-dir", str(tmp_path / "r"), "--no-compile-cache"]) == 2
    err = capsys.readouterr().err
    assert "Environment 'no_such_module_xyz:make_env': cannot import it" in err
    assert "Traceback" not in err
