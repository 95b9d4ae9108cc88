"""Runs whose outcome is bad still end as documented, and every printed rate is true.

* Every seed of a configuration diverged, or no episode ever finished: ``jaxrl train`` ends
  with its warning and exit status (3, or 0 with ``--allow-divergence``) instead of a crash,
  and the table, the figures, ``jaxrl plot`` and ``jaxrl eval`` say why there is no number.
* The progress lines' steps/s and ETA come from the time the work took, the first segment's
  included: every printed rate is within 10x of the run's measured ``env_steps_per_s`` (a
  loose factor: the rates of a one-second run on a busy machine vary; the bug was 10^4x).

The learner here (``--algo tests.test_cli_trust``) is the toy of ``tests/test_cli.py`` with
two more knobs: ``work`` matrix products per update (a run whose time goes into its updates,
not the per-call overhead) and ``episodes=0`` (no episode ever ends).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl.cli import main
from jaxrl.config import check_positive_int, check_range
from jaxrl.training import Trainer
from jaxrl.workflow import plotting
from jaxrl.workflow.progress import Progress

BASE = ["--algo", "tests.test_cli_trust", "--env", "chain", "--no-compile-cache"]


@dataclasses.dataclass(frozen=True)
class TrustConfig:
    """x <- growth ((1 - rate) x + noise), with ``work`` 64x64 matrix products per update."""

    num_updates: int = 12  # updates per run
    rate: float = 0.5  # numeric: mixing rate
    growth: float = 1.0  # numeric: 1e30 overflows within two updates (a diverged run)
    work: int = 0  # 64x64 matrix products per update (time spent in the program)
    episodes: int = 1  # 0: no episode ever ends (episode_return is NaN on every update)

    def __post_init__(self):
        check_positive_int("num_updates", self.num_updates)
        check_range("rate", self.rate, 0.0, 1.0)
        check_range("growth", self.growth, 0.0, 1e38)


def make_train(config: TrustConfig, env, env_params) -> Trainer:
    def init(key):
        return {"x": jnp.zeros(()), "key": key, "steps": jnp.int32(0)}

    def update(carry):
        key, sub = jax.random.split(carry["key"])
        x = config.growth * ((1 - config.rate) * carry["x"] + jax.random.normal(sub))
        m = jnp.eye(64) + 1e-3 * x
        m = jax.lax.fori_loop(0, config.work, lambda _, a: jnp.tanh(a @ a), m)
        x = x + 0.0 * m[0, 0]  # (the products are part of the update)
        steps = carry["steps"] + 10
        ret = x if config.episodes else jnp.full((), jnp.nan)
        metrics = {"env_steps": steps, "episode_return": ret, "loss": x * x}
        return {"x": x, "key": key, "steps": steps}, metrics

    return Trainer(init, update, config.num_updates)


def make_policy(config: TrustConfig, env, env_params):
    def act(carry, obs, key=None):
        return (carry["x"] > 0).astype(jnp.int32)

    return act


@pytest.fixture
def figure_texts(monkeypatch):
    """``{file name: every text of the figure}`` of each figure :func:`plot_runs` saves."""
    texts = {}
    save = plotting._save

    def spy(fig, path):
        import matplotlib.text

        texts[path.name] = [t.get_text() for t in fig.findobj(matplotlib.text.Text)]
        return save(fig, path)

    monkeypatch.setattr(plotting, "_save", spy)
    return texts


# -- item 1: every seed diverged, or no episode finished -----------------------------------


@pytest.mark.parametrize("allow, code", [(False, 3), (True, 0)])
def test_every_seed_diverged_ends_with_the_warning(
    tmp_path, capsys, recwarn, figure_texts, allow, code
):
    d = tmp_path / "run"
    args = ["--growth", "1e30", "--num-seeds", "2", "--segment-updates", "4", "--no-progress"]
    args += ["--allow-divergence"] if allow else []
    assert main(["train", *BASE, *args, "--run-dir", str(d)]) == code
    out, err = capsys.readouterr()
    assert "2 of 2 runs diverged" in err and "error" not in err and "Traceback" not in err
    assert ("Exit status 3" in err) != allow
    assert "| no usable runs (2 diverged) | - |" in out
    assert not [w for w in recwarn if "No artists" in str(w.message)]
    for name in ("learning_curves.png", "aggregate.png"):
        assert (d / "plots" / name).is_file()
        assert any("no usable runs (2 diverged)" in t for t in figure_texts[name]), name
    summary = json.loads((d / "summary.json").read_text())
    assert summary["diverged_runs"] == 2 and summary["configs"][0]["finished"] == 0

    figure_texts.clear()
    assert main(["plot", str(d), "--out", str(tmp_path / "plots")]) == 0
    assert any("no usable runs (2 diverged)" in t for t in figure_texts["aggregate.png"])
    assert main(["eval", str(d), "--episodes", "2"]) == 0
    out, err = capsys.readouterr()
    assert "no usable runs (2 diverged)" in out and not err


def test_a_configuration_without_usable_runs_among_others(tmp_path, capsys, figure_texts):
    """One grid point diverged on every seed, the other learned: both are shown, each with
    what it has."""
    d = tmp_path / "run"
    args = ["--grid", "growth=1,1e30", "--num-seeds", "2", "--fused", "--no-progress"]
    assert main(["train", *BASE, *args, "--allow-divergence", "--run-dir", str(d)]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if re.match(r"\| [01] \|", line)]
    assert "no usable runs" not in lines[0] and "| no usable runs (2 diverged) |" in lines[1]
    curves, bars = figure_texts["learning_curves.png"], figure_texts["aggregate.png"]
    assert any("growth=1e+30: no usable runs (2 diverged)" in t for t in curves)  # legend
    assert any(t.startswith("growth=1 (n=2)") for t in curves)
    assert "no usable runs (2 diverged)" in bars and "growth=1" in bars  # bar text, tick


def test_no_finished_episode(tmp_path, capsys, figure_texts):
    d = tmp_path / "run"
    args = ["--episodes", "0", "--num-seeds", "2", "--fused", "--no-progress"]
    assert main(["train", *BASE, *args, "--run-dir", str(d)]) == 0
    out, err = capsys.readouterr()
    assert "| 2 | 0 | 0 | no finished episodes | - |" in out and "error" not in err
    for name in ("learning_curves.png", "aggregate.png"):
        assert any("no finished episodes" in t for t in figure_texts[name]), name


# -- item 2: printed rates are true ----------------------------------------------------------


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_rates_count_the_time_the_work_took(monkeypatch):
    """Restored steps and paused (compile) seconds are left out; the first report's rate is
    the first segment's, and the ETA is the remaining updates at the timed rate."""
    clock = FakeClock()
    monkeypatch.setattr("jaxrl.workflow.progress.time.perf_counter", clock)
    stream = io.StringIO()
    p = Progress([100, 100], [4, 4], stream=stream, bar=False, log_every_s=0.0)
    p.start_chunk(0, updates_done=20, env_steps=4 * 20 * 10.0)  # restored: 800 steps
    compiling = [0.0]
    p.start_clock(lambda: compiling[0])
    clock.now += 5.0
    compiling[0] = 1.0  # a second of it compiling
    p.report(30, 30 * 10.0, 1.0)  # 10 updates x 4 runs x 10 steps in 4 s
    assert p.steps_per_second() == pytest.approx(400 / 4.0)
    assert p.eta_seconds() == pytest.approx((200 - 30) * 4.0 / 10)
    clock.now += 6.0
    p.report(90, 90 * 10.0, 1.0)
    assert p.steps_per_second() == pytest.approx(4 * 70 * 10 / 10.0)
    p.finish_chunk()
    clock.now += 50.0  # between chunks: not counted
    p.start_chunk(1)
    p.start_clock()
    clock.now += 2.0
    p.report(20, 200.0, 1.0)
    assert p.steps_per_second() == pytest.approx((4 * 70 * 10 + 4 * 20 * 10) / 12.0)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "[jaxrl] 30/200 updates steps 1.2k steps/s 100 return 1 eta 00:01:08"


def test_progress_bar_shows_only_its_own_rates():
    stream = io.StringIO()
    p = Progress(10, [1], stream=stream, bar=True)
    p.start_chunk(0, 5, 50.0)
    p.start_clock()
    p.report(6, 60.0, 1.0)
    p.close()
    text = stream.getvalue()
    assert "steps/s" in text and "upd/s" not in text and "?upd" not in text


def _printed_rates(err: str) -> list[float]:
    scale = {"": 1.0, "k": 1e3, "M": 1e6, "G": 1e9}
    found = re.findall(r"steps/s ([0-9.]+)([kMG]?) ", err)
    return [float(v) * scale[u] for v, u in found]


@pytest.mark.parametrize(
    "mode", [["--segment-updates", "20"], ["--fused", "--progress-interval", "20"]]
)
def test_every_printed_rate_is_near_the_measured_rate(tmp_path, capsys, mode):
    """Each progress line's steps/s against env steps / training time of the whole run
    (summary.json's env_steps_per_s): the first line's rate used to be 1e4x too high."""
    d = tmp_path / "run"
    args = ["--work", "150", "--num-updates", "200", "--num-seeds", "2", "--no-plots"]
    assert (
        main(["train", *BASE, *args, *mode, "--checkpoint-every", "100", "--run-dir", str(d)]) == 0
    )
    err = capsys.readouterr().err
    rates = _printed_rates(err)
    assert len(rates) >= 2, err  # the first line and the last
    measured = json.loads((d / "summary.json").read_text())["env_steps_per_s"]
    assert math.isfinite(measured) and measured > 0
    for rate in rates:
        assert measured / 10 < rate < measured * 10, (rates, measured, err)
    assert np.all(np.isfinite(rates))
