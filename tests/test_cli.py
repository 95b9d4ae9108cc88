"""The jaxrl command line: parsing errors, runs on disk, resume (also after SIGKILL), sharding.

Most tests call ``jaxrl.cli.main`` in-process with a toy learner defined here (``--algo
tests.test_cli``: cheap to compile, typed keys in its carry); the subprocess tests run the
real tabular learner end to end, a SIGKILLed run, and a 4-device sharded run.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from jaxrl.cli import main
from jaxrl.config import check_positive_int, check_range
from jaxrl.training import Trainer
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.runs import sort_rows
from tests.in_process import pythonpath

ROOT = Path(__file__).resolve().parent.parent
TOY = [
    "--algo",
    "tests.test_cli",
    "--env",
    "chain",
    "--no-compile-cache",
    "--no-progress",
    "--no-plots",
]


@dataclasses.dataclass(frozen=True)
class ToyConfig:
    """A stochastic toy learner: x <- (1 - rate) x + noise per update."""

    num_updates: int = 12  # updates per run
    rate: float = 0.5  # numeric: mixing rate
    steps_per_update: int = 10  # env steps counted per update
    growth: float = 1.0  # numeric: x is multiplied by this (1e30 overflows: a diverged run)

    def __post_init__(self):
        check_positive_int("num_updates", self.num_updates)
        check_range("rate", self.rate, 0.0, 1.0)
        check_range("growth", self.growth, 0.0, 1e38)


def make_train(config: ToyConfig, env, env_params) -> Trainer:
    def init(key):
        return {"x": jnp.zeros(()), "key": key, "steps": jnp.int32(0)}

    def update(carry):
        key, sub = jax.random.split(carry["key"])
        x = config.growth * ((1 - config.rate) * carry["x"] + jax.random.normal(sub))
        steps = carry["steps"] + config.steps_per_update
        metrics = {"env_steps": steps, "episode_return": x, "loss": x * x}
        return {"x": x, "key": key, "steps": steps}, metrics

    return Trainer(init, update, config.num_updates)


def make_policy(config: ToyConfig, env, env_params):
    """Greedy: action 1 when x > 0 (so the evaluation depends on the trained carry)."""

    def act(carry, obs, key=None):
        if key is not None:
            return jax.random.bernoulli(key).astype(jnp.int32)
        return (carry["x"] > 0).astype(jnp.int32)

    return act


def run_cli(*args, expect: int = 0) -> None:
    code = main(["train", *TOY, *map(str, args)])
    assert code == expect


def metrics(run_dir) -> dict[str, np.ndarray]:
    """The run's table sorted by (config, seed, update): rows are written chunk by chunk."""
    return sort_rows(RunDir(run_dir).read_metrics())


def final_leaves(run_dir, chunk: int = 0) -> list[np.ndarray]:
    from jaxrl.workflow.checkpoint import load_tree

    tree = load_tree(Path(run_dir) / "final" / f"chunk_{chunk:04d}")
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def assert_same_run(a, b) -> None:
    """Same metrics table and the same final carry (every leaf, bit for bit)."""
    ma, mb = metrics(a), metrics(b)
    assert ma.keys() == mb.keys()
    for k in ma:
        np.testing.assert_array_equal(ma[k], mb[k], err_msg=k)
    la, lb = final_leaves(a), final_leaves(b)
    assert len(la) == len(lb) > 0
    for x, y in zip(la, lb, strict=True):
        np.testing.assert_array_equal(x, y)


# -- parsing and validation ----------------------------------------------------------------


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--rate", "2.0"], "rate must be in"),  # the config's own check names the field
        (["--rate", "abc"], "--rate"),  # wrong type
        (["--bogus", "1"], "--bogus"),  # unknown flag
        (["--grid", "learning_rate=0.1"], "'learning_rate' is not a field"),
        (["--grid", "rate=0.1,x"], "--grid rate: 'x' is not a number"),
        (["--grid", "rate=0.5,1.5"], "rate must be in"),
        (["--grid", "num_updates=0.5"], "not an integer"),
        (["--num-seeds", "0"], "--num-seeds"),
    ],
)
def test_bad_arguments_name_the_field(capsys, args, needle):
    assert main(["train", *TOY, *args]) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err


def test_help_lists_every_config_field_with_default(capsys):
    assert main(["train", "--algo", "tests.test_cli", "--help"]) == 0
    out = capsys.readouterr().out
    for field in ("--num-updates", "--rate", "--steps-per-update", "--grid", "--segment-updates"):
        assert field in out
    assert "mixing rate" in out and "(default: 0.5)" in out


def test_config_file_errors(tmp_path, capsys):
    def check(text, needle):
        path = tmp_path / "c.yaml"
        path.write_text(text)
        assert main(["train", "--config", str(path), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert needle in err, err

    base = "algo: tests.test_cli\nenv: chain\n"
    check(base + "config: {rat: 0.1}\n", "unknown ToyConfig field(s) 'rat' (did you mean 'rate'?)")
    check(base + "config: {num_updates: ten}\n", "num_updates must be an int")
    check(base + "config: {rate: 3}\n", "rate must be in")
    check(base + "seeds: 3\n", "unknown key(s) 'seeds'")
    check(base + "config: [1, 2\n", "is not valid YAML")
    check("env: chain\n", "--algo is required")


# -- runs on disk --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    """A 2-point grid x 3 seeds sweep in segments of 5 updates (12 updates: 5 + 5 + 2)."""
    d = tmp_path_factory.mktemp("runs") / "sweep"
    run_cli("--grid", "rate=0.1,0.9", "--num-seeds", 3, "--segment-updates", 5, "--run-dir", d)
    return d


def test_run_directory_contents(sweep_run):
    rd = RunDir(sweep_run)
    for path in (rd.config, rd.environment, rd.metrics_csv, rd.summary, rd.final_dir(0)):
        assert path.exists(), path
    m = metrics(sweep_run)
    assert len(m["update"]) == 2 * 3 * 12  # configs x seeds x updates
    assert list(m)[:6] == ["config", "rate", "seed", "update", "env_steps", "episode_return"]
    np.testing.assert_array_equal(m["env_steps"], 10 * m["update"])
    # Seed k at rate 0.9 equals that seed trained alone (fold_in(key(0), k)).
    key = jax.random.fold_in(jax.random.key(0), 2)
    _, alone = jax.jit(make_train(ToyConfig(rate=np.float32(0.9)), None, None))(key)
    rows = (m["config"] == 1) & (m["seed"] == 2)
    np.testing.assert_array_equal(m["episode_return"][rows], np.asarray(alone["episode_return"]))
    # The CSV holds the same values as the npz.
    from jaxrl.workflow.runs import read_csv

    raw, csv = rd.read_metrics(), read_csv(rd.metrics_csv)
    assert list(csv) == list(raw)
    np.testing.assert_array_equal(csv["episode_return"].astype(np.float32), raw["episode_return"])
    np.testing.assert_array_equal(csv["update"], raw["update"])
    summary = yaml.safe_load(rd.summary.read_text())
    assert [c["rate"] for c in summary["configs"]] == pytest.approx([0.1, 0.9])
    last = m["update"] == 12  # the last 10% of 12 updates, rounded
    want = [m["episode_return"][(m["config"] == c) & last].mean() for c in (0, 1)]
    assert [c["mean"] for c in summary["configs"]] == pytest.approx(want, rel=1e-5)
    assert summary["timing"]["compile_total_s"] > 0 and summary["env_steps"] == 6 * 120


def test_rerun_from_config_yaml_and_fused_mode_give_the_same_results(sweep_run, tmp_path):
    run_cli("--config", RunDir(sweep_run).config, "--run-dir", tmp_path / "again")
    assert_same_run(sweep_run, tmp_path / "again")
    spec = yaml.safe_load((tmp_path / "again" / "config.yaml").read_text())
    assert spec["grid"] == {"rate": [0.1, 0.9]} and spec["segment_updates"] == 5
    run_cli("--grid", "rate=0.1,0.9", "--num-seeds", 3, "--fused", "--run-dir", tmp_path / "f")
    assert_same_run(sweep_run, tmp_path / "f")


def test_existing_run_dir_is_not_overwritten(sweep_run, capsys):
    before = RunDir(sweep_run).metrics_npz.stat().st_mtime_ns
    run_cli("--run-dir", sweep_run, expect=2)
    assert "already exists" in capsys.readouterr().err
    assert RunDir(sweep_run).metrics_npz.stat().st_mtime_ns == before


def test_plot_one_and_several_runs(sweep_run, tmp_path):
    assert main(["plot", str(sweep_run)]) == 0
    assert (sweep_run / "plots" / "learning_curves.png").stat().st_size > 1000
    assert main(["plot", str(sweep_run), str(sweep_run), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000
    assert (tmp_path / "aggregate.png").stat().st_size > 1000


# -- resume --------------------------------------------------------------------------------


def test_resume_equals_uninterrupted_and_skips_finished_chunks(sweep_run, tmp_path, capsys):
    # 6 runs in chunks of 2 (3 chunks) of 3 segments each: stop after 4 segments (inside
    # chunk 1), then resume.
    d = tmp_path / "chunked"
    common = ["--grid", "rate=0.1,0.9", "--num-seeds", 3, "--segment-updates", 4]
    run_cli(*common, "--chunk-size", 2, "--run-dir", d, "--stop-after", 4)
    rd = RunDir(d)
    assert sorted(rd.finished_chunks()) == [0] and not rd.metrics_npz.exists()
    chunk0 = rd.chunk_file(0).stat().st_mtime_ns
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    assert sorted(rd.finished_chunks()) == [0, 1, 2]
    assert rd.chunk_file(0).stat().st_mtime_ns == chunk0  # not redone
    m, ref = metrics(d), metrics(sweep_run)
    for k in ref:
        np.testing.assert_array_equal(m[k], ref[k], err_msg=k)
    # Resuming with a changed setting is refused, naming the setting.
    capsys.readouterr()
    assert main(["train", "--resume", str(d), "--rate", "0.3"]) == 2
    assert "config.rate" in capsys.readouterr().err


def test_resume_of_single_chunk_mid_run(sweep_run, tmp_path):
    d = tmp_path / "stopped"
    run_cli(
        "--grid",
        "rate=0.1,0.9",
        "--num-seeds",
        3,
        "--segment-updates",
        5,
        "--run-dir",
        d,
        "--stop-after",
        1,
    )
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    assert_same_run(sweep_run, d)


def test_mismatched_and_damaged_checkpoints(sweep_run, tmp_path, capsys):
    import shutil

    d = tmp_path / "run"
    run_cli("--segment-updates", 3, "--run-dir", d, "--stop-after", 2)
    saved = tmp_path / "saved"
    shutil.copytree(d / "checkpoints", saved)
    # Checkpoints of another configuration (the sweep's) in this run directory.
    shutil.rmtree(d / "checkpoints")
    shutil.copytree(sweep_run / "checkpoints", d / "checkpoints")
    capsys.readouterr()
    assert main(["train", "--resume", str(d), "--no-progress"]) == 2
    assert "different run configuration" in capsys.readouterr().err
    # A damaged latest checkpoint: a warning naming it, then the previous one is used, and
    # the run ends as the uninterrupted one does.
    shutil.rmtree(d / "checkpoints")
    shutil.copytree(saved, d / "checkpoints")
    latest = max((d / "checkpoints").glob("[0-9]*"), key=lambda p: int(p.name))
    (latest / "carry" / "manifest.ocdbt").write_bytes(b"garbage")
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"{latest} is damaged or unreadable" in err and "Falling back to checkpoint" in err
    assert "Traceback" not in err
    assert list((d / "checkpoints").glob(f"damaged-{latest.name}-*"))  # set aside, not deleted
    run_cli("--segment-updates", 3, "--run-dir", tmp_path / "ref")
    assert_same_run(d, tmp_path / "ref")
    assert (d / "metrics.csv").read_bytes() == (tmp_path / "ref" / "metrics.csv").read_bytes()


# -- subprocesses ---------------------------------------------------------------------------


def _env(**extra) -> dict[str, str]:
    """The test process's environment; ``XLA_FLAGS``: the suite's compiler flags (conftest)
    plus ``extra``'s, so a subprocess compiles as the test process does, on the same backend
    (results are compared with in-process runs bit for bit)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    flags = f"{os.environ.get('JAXRL_TEST_XLA_FLAGS', '')} {extra.pop('XLA_FLAGS', '')}".strip()
    platform = {"JAX_PLATFORMS": "cpu"} if jax.default_backend() == "cpu" else {}
    return {**env, "PYTHONPATH": pythonpath(ROOT), **platform, "XLA_FLAGS": flags, **extra}


def _jaxrl(*args, env=None, timeout=240) -> subprocess.CompletedProcess:
    out = subprocess.run(
        [sys.executable, "-m", "jaxrl", *map(str, args)],
        cwd=ROOT,
        env=env or _env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out


def test_end_to_end_tabular_train_stop_resume_plot(tmp_path):
    """The real tabular learner as separate processes sharing a compilation cache: train
    (stopped after one segment), then resume, which completes the run and draws the plots.
    (Bit-for-bit equality of resumed runs is checked in-process and after SIGKILL below.)"""
    env = _env(JAXRL_CACHE_DIR=str(tmp_path / "cache"))
    a = tmp_path / "a"
    _jaxrl(
        "train",
        "--algo",
        "tabular",
        "--env",
        "cliff_walking",
        "--num-episodes",
        6,
        "--num-seeds",
        2,
        "--segment-updates",
        3,
        "--max-episode-steps",
        200,
        "--run-dir",
        a,
        "--stop-after",
        1,
        env=env,
    )
    rd = RunDir(a)
    assert not rd.metrics_npz.exists() and any((tmp_path / "cache").iterdir())
    out = _jaxrl("train", "--resume", a, env=env)
    assert "| config | seeds |" in out.stdout
    m = metrics(a)
    np.testing.assert_array_equal(m["update"], np.tile(np.arange(1, 7), 2))
    assert np.all(np.diff(m["env_steps"].reshape(2, 6), axis=1) > 0)  # episodes took steps
    assert (a / "plots" / "learning_curves.png").is_file() and (
        a / "plots" / "aggregate.png"
    ).is_file()
    summary = yaml.safe_load(rd.summary.read_text())
    assert summary["resumed"] and summary["complete"] and len(summary["configs"]) == 1


def test_sigkill_mid_run_resumes_from_last_checkpoint(tmp_path):
    d, ref = tmp_path / "killed", tmp_path / "ref"
    args = ["--num-updates", 100, "--segment-updates", 1]
    log = tmp_path / "log.txt"
    with open(log, "w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "jaxrl", "train", *TOY, *map(str, args), "--run-dir", str(d)],
            cwd=ROOT,
            env=_env(),
            stdout=f,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.time() + 120
        while not any(
            p.parent.name.isdigit() for p in (d / "checkpoints").glob("*/commit_success.txt")
        ):
            assert proc.poll() is None, log.read_text()[-3000:]
            assert time.time() < deadline, "no checkpoint appeared"
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL  # killed mid-run, not finished
    assert not RunDir(d).metrics_npz.exists()
    steps = [int(p.name) for p in (d / "checkpoints").iterdir() if p.name.isdigit()]
    assert steps and max(steps) < 100  # what was written survives; resume starts from it
    # Resume (checkpointing only at the end) and compare with an uninterrupted fused run.
    assert main(["train", "--resume", str(d), "--no-progress", "--checkpoint-every", "1000"]) == 0
    run_cli("--num-updates", 100, "--fused", "--run-dir", ref)
    assert_same_run(d, ref)


def test_sharded_over_four_cpu_devices_equals_one_device(sweep_run, tmp_path):
    """The sweep fixture's 6 runs over 4 CPU devices (chunk padded to 8), with in-program
    progress callbacks, give the single-device results. (On another backend the one-device
    reference is a CPU run too: results are compared bit for bit on one backend.)"""
    d4 = tmp_path / "four"
    args = [*TOY, "--grid", "rate=0.1,0.9", "--num-seeds", 3, "--segment-updates", 5]
    env4 = _env(XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    out = _jaxrl("train", *args, "--run-dir", d4, "--progress", "--progress-interval", 2, env=env4)
    assert "Traceback" not in out.stderr and "12/12 updates" in out.stderr
    assert yaml.safe_load((d4 / "environment.json").read_text())["device_count"] == 4
    assert yaml.safe_load((d4 / "config.yaml").read_text())["chunk_size"] == 8  # 6 -> 8
    reference = sweep_run
    if jax.default_backend() != "cpu":
        reference = tmp_path / "one"
        _jaxrl("train", *args, "--run-dir", reference, env=_env(JAX_PLATFORMS="cpu"))
    assert_same_run(d4, reference)
