"""``jaxrl --version`` and ``jaxrl list`` name the versions, the backend and the devices that
JAX itself reports, on whatever backend the suite runs; the version is the same in
pyproject.toml, ``jaxrl.__version__`` and CITATION.cff."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import jaxrl

ROOT = Path(__file__).resolve().parent.parent

# JAX's own answers, in a process of their own (as the command runs in one).
JAX_SAYS = """
import json, jax, jaxlib
print(json.dumps({"jax": jax.__version__, "jaxlib": jaxlib.__version__,
                  "backend": jax.default_backend(),
                  "devices": [(str(d), d.device_kind) for d in jax.local_devices()]}))
"""


def _run(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **env},
    )


@pytest.fixture(scope="module")
def jax_says() -> dict:
    out = _run("-c", JAX_SAYS)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _expected(info: dict) -> str:
    kinds: dict[str, list[str]] = {}
    for name, kind in info["devices"]:
        kinds.setdefault(kind, []).append(name)
    devices = "; ".join(f"{', '.join(names)} ({kind})" for kind, names in kinds.items())
    return (
        f"jaxrl {jaxrl.__version__} · jax {info['jax']} · jaxlib {info['jaxlib']} · "
        f"backend {info['backend']} · devices: {devices}"
    )


def test_version_names_jax_backend_and_devices(jax_says):
    out = _run("-m", "jaxrl", "--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == _expected(jax_says)


def test_list_starts_with_the_platform(jax_says):
    out = _run("-m", "jaxrl", "list")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == _expected(jax_says)
    assert "environments:" in lines and "algorithms:" in lines
    assert "  CartPole-v1" in lines


@pytest.mark.parametrize("command", ["--version", "list"])
def test_no_backend_is_exit_status_2(command, jax_says):
    """A backend JAX cannot start is reported after the versions, not as a traceback."""
    out = _run("-m", "jaxrl", command, JAX_PLATFORMS="no_such_platform")
    assert out.returncode == 2, out.stderr
    prefix = f"jaxrl {jaxrl.__version__} · jax {jax_says['jax']} · jaxlib {jax_says['jaxlib']}"
    assert out.stdout.startswith(f"{prefix} · backend unavailable: ")
    assert "no_such_platform" in out.stdout and "environments:" not in out.stdout


def test_version_matches_pyproject_and_citation():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert jaxrl.__version__ == project["version"]
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(r"^cff-version: 1\.2\.0$", cff, re.M)
    assert re.search(rf"^version: \"?{re.escape(project['version'])}\"?$", cff, re.M)
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert f"## [{project['version']}]" in changelog
