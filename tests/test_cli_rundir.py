"""Run directories you can trust: --overwrite only removes what jaxrl wrote, a lock per run,
metrics.csv on disk while the run goes, checkpoint fallback, resume bookkeeping, checks that
come before compiling (writability, disk), file modes, the resolved config.

In-process ``jaxrl.cli.main`` with the toy learner of ``tests/test_cli.py`` (cheap to compile).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jaxrl.cli import main
from jaxrl.cli.lock import RunLock
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.runs import read_csv, sort_rows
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
# 2 configs x 2 seeds in chunks of 2 (2 chunks), 12 updates in segments of 3 (4 per chunk).
SWEEP = [
    "--grid",
    "rate=0.1,0.9",
    "--num-seeds",
    "2",
    "--segment-updates",
    "3",
    "--chunk-size",
    "2",
]


def train(*args, expect: int = 0) -> None:
    assert main(["train", *TOY, *map(str, args)]) == expect


def snapshot(path: Path) -> dict[str, tuple[int, int]]:
    """``{relative path: (mtime_ns, size)}`` of every file under ``path``."""
    out = {}
    for p in sorted(path.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(path))] = (st.st_mtime_ns, st.st_size)
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted sweep."""
    d = tmp_path_factory.mktemp("ref") / "run"
    train(*SWEEP, "--run-dir", d)
    return d


# -- 1. --overwrite removes only what jaxrl wrote -------------------------------------------


def test_overwrite_refuses_a_folder_that_is_not_a_run_directory(tmp_path, capsys):
    d = tmp_path / "thesis"
    (d / "src").mkdir(parents=True)
    (d / "config.yaml").write_text("algo: tests.test_cli\nenv: chain\n")
    (d / "notes.txt").write_text("my notes")
    (d / "src" / "thesis.tex").write_text("\\documentclass{article}")
    before = snapshot(d)
    train("--run-dir", d, "--overwrite", expect=2)
    err = capsys.readouterr().err
    assert "refuses to delete" in err and "not a jaxrl run directory" in err
    assert snapshot(d) == before


def test_overwrite_refuses_unknown_files_and_lists_them(tmp_path, capsys):
    d = tmp_path / "run"
    train("--run-dir", d)
    marker = json.loads((d / ".jaxrl-run").read_text())
    assert len(marker["run_id"]) == 32 and "metrics.csv" in marker["files"]
    (d / "notes.txt").write_text("mine")
    (d / "chunks" / "mine.txt").write_text("mine too")
    before = snapshot(d)
    capsys.readouterr()
    train("--run-dir", d, "--overwrite", expect=2)
    err = capsys.readouterr().err
    assert "files jaxrl did not write: chunks/mine.txt, notes.txt" in err
    assert snapshot(d) == before
    # Without them it is replaced: a new run id, the old outputs gone.
    (d / "notes.txt").unlink()
    (d / "chunks" / "mine.txt").unlink()
    train("--run-dir", d, "--overwrite", "--rate", "0.3")
    assert json.loads((d / ".jaxrl-run").read_text())["run_id"] != marker["run_id"]
    assert "rate: 0.3" in (d / "config.yaml").read_text()
    assert not (d / "plots").exists()  # (this run draws no plots)


# -- 2. one process per run directory --------------------------------------------------------


def test_locked_run_directory_is_refused_naming_the_holder(tmp_path, capsys):
    d = tmp_path / "run"
    train(*SWEEP, "--run-dir", d, "--stop-after", 2)
    before = snapshot(d)
    with RunLock(d / ".jaxrl-lock"):
        capsys.readouterr()
        assert main(["train", "--resume", str(d), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"in use by PID {os.getpid()}" in err
        train("--run-dir", d, "--overwrite", expect=2)
        assert f"PID {os.getpid()}" in capsys.readouterr().err
    assert {k: v for k, v in snapshot(d).items() if k != ".jaxrl-lock"} == {
        k: v for k, v in before.items() if k != ".jaxrl-lock"
    }


def test_stale_lock_of_a_killed_process_does_not_block_resume(tmp_path, reference):
    d = tmp_path / "run"
    train(*SWEEP, "--run-dir", d, "--stop-after", 2)
    code = (
        "import sys, time; from jaxrl.cli.lock import RunLock; "
        f"RunLock({str(d / '.jaxrl-lock')!r}).acquire(); print('locked', flush=True); "
        "time.sleep(600)"
    )
    env = {**os.environ, "PYTHONPATH": pythonpath(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "locked"
        assert main(["train", "--resume", str(d), "--no-progress"]) == 2  # held: refused
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert f"PID {proc.pid}" in (d / ".jaxrl-lock").read_text()  # the stale file stays
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    assert (d / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()


# -- A. metrics.csv while the run goes; C. damaged and missing checkpoints --------------------


def test_metrics_csv_is_a_prefix_while_running_and_exact_after_resume(tmp_path, reference):
    full = (reference / "metrics.csv").read_bytes()
    d = tmp_path / "run"
    train(*SWEEP, "--run-dir", d, "--stop-after", 6)  # chunk 0 done, 2 segments of chunk 1
    part = (d / "metrics.csv").read_bytes()
    assert 0 < len(part) < len(full) and full.startswith(part)
    assert part.count(b"\n") == 1 + 2 * 12 + 2 * 6  # header, chunk 0, 6 updates of chunk 1
    assert main(["plot", str(d)]) == 0  # an interrupted run can be plotted
    assert (d / "plots" / "learning_curves.png").stat().st_size > 1000
    # A crash after rows were appended but before their checkpoint: rows past the committed
    # prefix (and a half-written line) are cut back on resume, so nothing is duplicated.
    with open(d / "metrics.csv", "ab") as f:
        f.write(part[-200:] + b"3,0.9,1,7,70,-0.5")
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    assert (d / "metrics.csv").read_bytes() == full
    m, ref = sort_rows(RunDir(d).read_metrics()), sort_rows(RunDir(reference).read_metrics())
    for k in ref:
        np.testing.assert_array_equal(m[k], ref[k], err_msg=k)


def test_reader_skips_a_half_written_last_line(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("config,seed,update,x\n0,0,1,0.5\n0,0,2,0.2")
    cols = read_csv(path)
    np.testing.assert_array_equal(cols["update"], [1])


def test_damaged_checkpoints_fall_back_and_empty_checkpoints_are_an_error(
    tmp_path, reference, capsys
):
    d = tmp_path / "run"
    train(*SWEEP, "--run-dir", d, "--stop-after", 7, "--keep-checkpoints", 5)
    steps = sorted(int(p.name) for p in (d / "checkpoints").iterdir() if p.name.isdigit())
    assert len(steps) >= 2
    for step in steps[-2:]:  # the two latest: fall back twice
        for f in (d / "checkpoints" / str(step) / "carry").rglob("*"):
            if f.is_file():
                f.write_bytes(b"garbage")
    saved = tmp_path / "saved"
    shutil.copytree(d, saved)
    capsys.readouterr()
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert err.count("is damaged or unreadable") == 2 and "Traceback" not in err
    assert (d / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()
    # An emptied checkpoints/ folder of an unfinished run is an error, not a restart.
    for p in (saved / "checkpoints").iterdir():
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    assert main(["train", "--resume", str(saved), "--no-progress"]) == 2
    assert "is empty, but this run wrote checkpoints there" in capsys.readouterr().err


# -- 4. resume bookkeeping --------------------------------------------------------------------


def test_timings_accumulate_over_launches(tmp_path):
    d = tmp_path / "run"
    train(*SWEEP, "--run-dir", d, "--stop-after", 5)
    assert main(["train", "--resume", str(d), "--no-progress"]) == 0
    s = json.loads((d / "summary.json").read_text())
    t = s["timing"]
    assert len(t["chunk_train_s"]) == 2 and t["train_s"] == pytest.approx(sum(t["chunk_train_s"]))
    # chunk 0 was trained by the first launch only: it still counts
    assert t["train_s"] > t["train_s_this_launch"] > 0
    assert s["env_steps_per_s"] == pytest.approx(s["env_steps"] / t["train_s"])


def test_resume_of_a_finished_run_changes_nothing(reference, capsys):
    before = snapshot(reference)
    summary = (reference / "summary.json").read_bytes()
    capsys.readouterr()
    assert main(["train", "--resume", str(reference), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "already complete" in out and "resolved config" not in out  # nothing compiled
    assert (reference / "summary.json").read_bytes() == summary
    assert snapshot(reference) == before


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--resume", "RUN", "--run-dir", "elsewhere"], "drop --run-dir"),
        (["--grid", "rate=0.1", "--grid", "rate=0.2"], "--grid rate is given twice"),
        (["--grid", "rate=0.1,0.1"], "repeated value"),
        (["--num-updates", "1.25e1"], "--num-updates"),
        (["--eval-every", "-1"], "--eval-every"),
    ],
)
def test_conflicting_flags_are_errors(reference, capsys, args, needle):
    args = [str(reference) if a == "RUN" else a for a in args]
    assert main(["train", *TOY, *args]) == 2
    assert needle in capsys.readouterr().err


# -- 6. errors before compiling, umask, integral floats ---------------------------------------


def test_unwritable_output_fails_before_compiling(capsys):
    t0 = time.perf_counter()
    train("--run-dir", "/sys/jaxrl-test/run", expect=2)
    err = capsys.readouterr()
    assert "Cannot write the run directory /sys/jaxrl-test/run" in err.err
    assert "chunk(s)" not in err.out and time.perf_counter() - t0 < 5


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_run_directory_on_resume_fails_before_compiling(tmp_path, capsys):
    d = tmp_path / "run"
    train("--run-dir", d, "--stop-after", 1, "--segment-updates", 3)
    d.chmod(0o555)
    try:
        assert main(["train", "--resume", str(d), "--no-progress"]) == 2
        assert "is not writable" in capsys.readouterr().err
    finally:
        d.chmod(0o755)


def test_unwritable_cache_is_a_warning(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("JAXRL_CACHE_DIR", "/sys/jaxrl-test/cache")
    args = [a for a in TOY if a != "--no-compile-cache"]
    assert main(["train", *args, "--run-dir", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "warning: compilation cache /sys/jaxrl-test/cache is not usable" in err
    assert (tmp_path / "run" / "summary.json").is_file()


def test_plot_unknown_metric_is_a_did_you_mean(reference, capsys):
    assert main(["plot", str(reference), "--metric", "episode_retrun"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'episode_return'" in err and "Traceback" not in err


def test_integral_floats_for_int_fields(tmp_path):
    train("--num-updates", "1.2e1", "--num-seeds", "2e0", "--run-dir", tmp_path / "a")
    spec = (tmp_path / "a" / "config.yaml").read_text()
    assert "num_updates: 12" in spec and "num_seeds: 2" in spec
    cfg = tmp_path / "c.yaml"
    cfg.write_text("algo: tests.test_cli\nenv: chain\nnum_seeds: 2.0\nconfig: {num_updates: 1e1}\n")
    assert (
        main(
            [
                "train",
                "--config",
                str(cfg),
                "--no-progress",
                "--no-plots",
                "--no-compile-cache",
                "--run-dir",
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    assert "num_updates: 10" in (tmp_path / "b" / "config.yaml").read_text()


def test_files_get_the_umask_mode(tmp_path):
    old = os.umask(0o027)
    try:
        train("--run-dir", tmp_path / "run", "--plots")
    finally:
        os.umask(old)
    d = tmp_path / "run"
    for name in (
        "metrics.csv",
        "metrics.npz",
        "summary.json",
        "config.yaml",
        ".jaxrl-run",
        "chunks/chunk_0000.npz",
        "plots/learning_curves.png",
    ):
        assert stat.S_IMODE((d / name).stat().st_mode) == 0o640, name


# -- B. the size of a run before compiling; D. what it prints ---------------------------------


def test_huge_sweep_is_refused_before_compiling(tmp_path, capsys):
    t0 = time.perf_counter()
    train("--num-seeds", "1e9", "--run-dir", tmp_path / "run", expect=2)
    err = capsys.readouterr().err
    assert "of disk and" in err and "free" in err and "--force" in err
    assert "1,000,000,000 runs" in err
    assert time.perf_counter() - t0 < 10
    assert not (tmp_path / "run" / "config.yaml").exists()


def test_prints_resolved_config_estimate_and_compile_time(tmp_path, capsys):
    args = [a for a in TOY if a != "--no-progress"]
    assert main(["train", *args, "--run-dir", str(tmp_path / "r"), "--rate", "0.25"]) == 0
    out, err = capsys.readouterr()
    assert "# resolved config" in out and "  rate: 0.25" in out and "  num_updates: 12" in out
    assert "1 runs (1 configs x 1 seeds), up to 12 updates each; disk ~" in out
    assert "[jaxrl] compiling..." in err and "[jaxrl] compiling: done in" in err
    assert "device memory per chunk" in out
