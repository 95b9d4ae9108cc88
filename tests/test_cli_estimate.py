"""The up-front estimate states evaluation's env steps against training's and warns, before
anything compiles, when evaluation's are more."""

from __future__ import annotations

import math

import pytest

import envs
from jaxrl.agents import ppo, reinforce, sac
from jaxrl.cli import main, prepare
from jaxrl.cli.preflight import EVAL_MAX_STEPS, EvalCost, episode_limit, eval_cost, update_env_steps
from jaxrl.tabular import TabularConfig

SAC = sac.SACConfig(total_timesteps=20_000)


def test_sac_on_pendulum_every_10_updates_is_160_times_training():
    cost = eval_cost(SAC, SAC.num_updates, eval_every=10, eval_episodes=8, time_limit=200)
    assert (cost.evaluations, cost.episode_steps, cost.train_steps) == (2_000, 200, 20_000)
    assert cost.eval_steps == 2_000 * 8 * 200 == 3_200_000
    assert cost.ratio == 160 and cost.share == pytest.approx(160 / 161)
    assert cost.describe() == (
        "training 20,000, evaluation up to 3,200,000 (2,000 evaluations x 8 episodes x up to "
        "200 steps; 99% of all)"
    )
    warning = cost.warning()
    assert "\n" not in warning
    assert warning.startswith("evaluation may take up to 160x the env steps of training")
    assert "(3,200,000 vs 20,000 per run)" in warning and "estimated from env steps" in warning
    # 12 evaluations (every 1,667 updates and after the last) of 1,600 steps: 19,200 <= 20,000
    assert "--eval-every 1,667 or more" in warning
    fits = eval_cost(SAC, SAC.num_updates, 1_667, 8, 200)
    assert fits.eval_steps == 12 * 1_600 and fits.warning() is None
    assert eval_cost(SAC, SAC.num_updates, 1_666, 8, 200).warning() is not None


@pytest.mark.parametrize(
    ("num_updates", "eval_every", "evaluations"), [(25, 10, 3), (20, 10, 2), (5, 10, 1)]
)
def test_evaluations_every_n_updates_and_after_the_last(num_updates, eval_every, evaluations):
    assert EvalCost(eval_every, 1, 1, num_updates, num_updates).evaluations == evaluations


def test_no_warning_within_training_and_none_without_a_training_count():
    assert EvalCost(5_000, 10, 200, 100_000, 100_000).warning() is None  # 4% of the steps
    unknown = EvalCost(1, 10, 1_000, 12, None)
    assert math.isnan(unknown.ratio) and unknown.warning() is None
    assert unknown.describe() == (
        "evaluation up to 120,000 (12 evaluations x 10 episodes x up to 1,000 steps)"
    )
    one_is_too_many = EvalCost(1, 10, 500, 2, 1_000).warning()
    assert "one evaluation alone takes more env steps than training" in one_is_too_many


def test_env_steps_of_an_update_per_learner_family():
    p = ppo.PPOConfig(num_envs=4, unroll_length=32, total_timesteps=10_000)
    assert update_env_steps(p, 500) == (4 * 32, False)
    assert update_env_steps(sac.SACConfig(num_envs=2, train_frequency=3), 200) == (6, False)
    r = reinforce.ReinforceConfig(num_envs=8, max_episode_steps=500)
    assert update_env_steps(r, 500) == (8 * 500, False)
    episodes = TabularConfig(max_episode_steps=300)
    assert update_env_steps(episodes, 100) == (100, True)  # the env's limit, a bound
    assert update_env_steps(episodes, None) == (300, True)
    steps = TabularConfig(num_steps=10_000, steps_per_update=1_000)
    assert update_env_steps(steps, 100) == (1_000, False)
    assert update_env_steps(object(), 100) == (None, False)


def test_time_limits_from_env_params_and_the_evaluation_cap():
    assert episode_limit(envs.make("Pendulum-v1")[1]) == 200
    assert episode_limit(envs.make("CartPole-v1")[1]) == 500
    assert episode_limit(envs.make("cliff_walking", max_steps_in_episode=50)[1]) == 50
    assert episode_limit(object()) is None
    assert eval_cost(SAC, 10, 10, 1, None).episode_steps == EVAL_MAX_STEPS
    assert eval_cost(SAC, 10, 10, 1, 5_000).episode_steps == EVAL_MAX_STEPS


def _train_until_build(monkeypatch, capsys, args, tmp_path):
    """``jaxrl train ARGS`` stopped where the sweep would be built (before compiling); the
    stdout printed by then."""
    seen = []

    def stop(state):
        seen.append(capsys.readouterr().out)
        raise ValueError("stopped before building the sweep")

    monkeypatch.setattr(prepare, "build", stop)
    argv = ["train", *args, "--no-compile-cache", "--no-progress", "--run-dir", str(tmp_path)]
    assert main(argv) == 2
    assert "stopped before building the sweep" in capsys.readouterr().err
    return seen[0]


def test_cli_warns_before_compiling(monkeypatch, capsys, tmp_path):
    args = [
        "--algo",
        "sac",
        "--env",
        "Pendulum-v1",
        "--total-timesteps",
        "20000",
        "--eval-every",
        "10",
        "--eval-episodes",
        "8",
    ]
    out = _train_until_build(monkeypatch, capsys, args, tmp_path / "r")
    lines = out.splitlines()
    (estimate,) = [line for line in lines if line.startswith("[jaxrl] 1 runs")]
    assert "env steps per run: training 20,000, evaluation up to 3,200,000" in estimate
    warnings = [line for line in lines if line.startswith("[jaxrl] warning: evaluation")]
    assert len(warnings) == 1 and "160x" in warnings[0]
    assert lines.index(warnings[0]) == lines.index(estimate) + 1


def test_cli_says_nothing_of_evaluation_within_training(monkeypatch, capsys, tmp_path):
    args = [
        "--algo",
        "sac",
        "--env",
        "Pendulum-v1",
        "--total-timesteps",
        "20000",
        "--eval-every",
        "5000",
        "--eval-episodes",
        "8",
    ]
    out = _train_until_build(monkeypatch, capsys, args, tmp_path / "r")
    assert (
        "evaluation up to 6,400 (4 evaluations x 8 episodes x up to 200 steps; 24% of all)" in out
    )
    assert "warning" not in out
    no_eval = _train_until_build(monkeypatch, capsys, args[:6], tmp_path / "s")
    assert "[jaxrl] 1 runs" in no_eval and "env steps per run" not in no_eval
