"""Importing the MJX envs prints nothing: mujoco.mjx's notice about its optional Warp backend
("Failed to import warp: ...") is dropped, and only that notice (issue 27, item 6)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from envs.mjx.quiet_import import without_warp_notice
from tests.in_process import pythonpath

ROOT = Path(__file__).resolve().parent.parent


def test_making_an_mjx_env_prints_no_warp_notice():
    code = "import envs; envs.make('hopper'); print('made')"
    env = {**os.environ, "PYTHONPATH": pythonpath(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == "made\n"
    for stream in (out.stdout, out.stderr):
        assert "Failed to import warp" not in stream
        assert "Failed to import mujoco_warp" not in stream


def test_only_the_warp_notice_is_dropped_and_stdout_is_restored(capsys):
    stdout = sys.stdout
    with without_warp_notice():
        print("Failed to import warp:", "No module named 'warp'")
        print("before", end=" ")
        print("after")
        print("Failed to import mujoco_warp:", "No module named 'warp'")
        print("error", file=sys.stderr)
        print("no newline", end="")
    assert sys.stdout is stdout
    print("outside: Failed to import warp: not filtered")
    out, err = capsys.readouterr()
    assert out == "before after\nno newline" + "outside: Failed to import warp: not filtered\n"
    assert err == "error\n"


def test_output_is_kept_when_the_block_raises(capsys):
    stdout = sys.stdout
    with pytest.raises(ImportError), without_warp_notice():
        print("Failed to import warp: x")
        print("kept")
        raise ImportError("boom")
    assert sys.stdout is stdout
    assert capsys.readouterr().out == "kept\n"
