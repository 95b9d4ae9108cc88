"""Two processes on one machine (CPU, gloo collectives, one device each) training one sweep
through ``--coordinator-address/--num-processes/--process-id``: the same results as one
process, process 0 writes the run directory, and a killed process is reported by the other
within ``--multihost-timeout`` (exit status 4) instead of a hang."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

from jaxrl.cli import main
from tests.in_process import pythonpath
from tests.test_cli import TOY, _env, _jaxrl, final_leaves, metrics

ROOT = Path(__file__).resolve().parent.parent


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _launch(args, run_dir: Path, logs: Path, timeout: int) -> list[subprocess.Popen]:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env.update(
        PYTHONPATH=pythonpath(ROOT),
        JAX_PLATFORMS="cpu",
        XLA_FLAGS=f"{os.environ.get('JAXRL_TEST_XLA_FLAGS', '')} "
        "--xla_force_host_platform_device_count=1",
    )  # XLA_FLAGS: conftest's flags too
    port = _port()
    procs = []
    for i in range(2):
        cmd = [
            sys.executable,
            "-m",
            "jaxrl",
            "train",
            *TOY,
            *map(str, args),
            "--run-dir",
            str(run_dir),
            "--coordinator-address",
            f"localhost:{port}",
            "--num-processes",
            "2",
            "--process-id",
            str(i),
            "--multihost-timeout",
            str(timeout),
        ]
        with open(logs / f"log{i}.txt", "w") as f:
            procs.append(
                subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
            )
    return procs


def test_two_processes_give_the_one_process_results(tmp_path):
    args = ["--grid", "rate=0.1,0.9", "--num-seeds", 3, "--segment-updates", 5]
    two, one = tmp_path / "two", tmp_path / "one"
    procs = _launch(args, two, tmp_path, timeout=120)
    try:  # the one-process reference runs here while the two processes start up
        if jax.default_backend() == "cpu":
            assert main(["train", *TOY, *map(str, args), "--run-dir", str(one)]) == 0
        else:  # the two processes run on the CPU: so does the reference (bit for bit)
            _jaxrl("train", *TOY, *args, "--run-dir", one, env=_env(JAX_PLATFORMS="cpu"))
        codes = [p.wait(timeout=300) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert codes == [0, 0], (tmp_path / "log0.txt").read_text()[-3000:] + (
        tmp_path / "log1.txt"
    ).read_text()[-3000:]
    env = yaml.safe_load((two / "environment.json").read_text())
    assert env["process_count"] == 2 and env["device_count"] == 2
    assert yaml.safe_load((two / "config.yaml").read_text())["chunk_size"] == 6
    assert (two / "metrics.csv").read_bytes() == (one / "metrics.csv").read_bytes()
    m2, m1 = metrics(two), metrics(one)
    for k in m1:
        np.testing.assert_array_equal(m2[k], m1[k], err_msg=k)
    for a, b in zip(final_leaves(two), final_leaves(one), strict=True):
        np.testing.assert_array_equal(a, b)
    # Process 0 alone wrote the summary table; both printed no traceback.
    assert "| config | rate |" in (tmp_path / "log0.txt").read_text()
    assert "| config | rate |" not in (tmp_path / "log1.txt").read_text()


def test_a_killed_process_is_reported_by_the_other(tmp_path):
    d = tmp_path / "run"
    timeout = 5  # the survivor's wait; every pause before the kill is well under it
    procs = _launch(["--num-updates", 5000, "--segment-updates", 1], d, tmp_path, timeout)
    try:
        deadline = time.time() + 180
        # Two checkpoints: every program is compiled (the watchdog pauses while compiling)
        # and both processes are in the steady loop of segments.
        while sum(p.name.isdigit() for p in (d / "checkpoints").glob("*")) < 2:
            assert all(p.poll() is None for p in procs), (tmp_path / "log0.txt").read_text()
            assert time.time() < deadline, "no checkpoint appeared"
            time.sleep(0.1)
        procs[1].send_signal(signal.SIGKILL)
        t0 = time.time()
        code = procs[0].wait(timeout=timeout + 60)
        waited = time.time() - t0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    log = (tmp_path / "log0.txt").read_text()
    assert code == 4, log[-3000:]
    # Either the watchdog (a collective that hangs) or the failed collective itself (gloo's
    # "Connection reset by peer") ends the survivor, the same way: one line, exit status 4.
    assert "another process has probably died" in log
    assert f"made no progress for {timeout}s" in log or "a collective failed" in log
    assert waited < timeout + 30


def test_a_failed_collective_exits_like_the_watchdog(monkeypatch, capsys):
    """gloo may report the dead peer before the watchdog fires: the same one line and exit
    status 4, through ``os._exit`` (the interpreter's ``jax.distributed`` shutdown barrier
    would wait for the dead peer and abort); unrelated errors and one-process runs return."""
    import jax

    from jaxrl.cli import multihost

    def fake_exit(code):
        raise SystemExit(code)

    monkeypatch.setattr(multihost.os, "_exit", fake_exit)
    lost = RuntimeError("UNKNOWN: Gloo AllGather failed: Read error: Connection reset by peer")
    multihost.exit_if_peer_lost(lost)  # one process: nothing to report
    monkeypatch.setattr(jax, "process_count", lambda: 2)
    multihost.exit_if_peer_lost(ValueError("learning_rate must be > 0"))  # not a peer
    with pytest.raises(SystemExit) as exc:
        multihost.exit_if_peer_lost(lost)
    assert exc.value.code == multihost.EXIT_PEER_LOST == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a collective failed (UNKNOWN: Gloo" in err
