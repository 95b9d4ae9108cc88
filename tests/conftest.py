"""Suite-wide set-up: XLA:CPU compiles at optimisation level 0, and the longest tests start first.

* Almost all of the suite's time is XLA compilation of small programs that then run for
  milliseconds. ``--xla_backend_optimization_level=0`` (LLVM -O0 for the generated CPU code)
  cuts the suite's CPU time by about a third; the programs, and every result the tests compare
  (bit for bit where they claim it), are the same. The flag goes into ``XLA_FLAGS`` before
  JAX's CPU backend starts, and into ``JAXRL_TEST_XLA_FLAGS`` so that tests that launch
  subprocesses with their own ``XLA_FLAGS`` pass it on (same compiler, same results). Set
  ``JAXRL_TEST_XLA_FLAGS=""`` (empty) to run the suite with XLA's default options.
  (``--xla_cpu_use_fusion_emitters=false`` would halve the time again, but then a segmented
  PPO run and the fused one differ in the last bit: the suite's bit-for-bit claims hold for
  the default emitters.)
* ``JAXRL_CACHE_DIR`` points at a temporary folder per test process, so the CLI runs of the
  tests never read or write the user's compilation cache.
* ``pytest -n 2`` (xdist ``--dist load``) hands tests out in collection order, so modules with
  the longest tests are collected first: the end of the run is short tests spread over both
  workers instead of one worker finishing an MJX compile alone.
"""

from __future__ import annotations

import os
import tempfile

import pytest

from tests.jax_config import restored_jax_config

FAST_XLA_FLAGS = "--xla_backend_optimization_level=0"
_flags = os.environ.setdefault("JAXRL_TEST_XLA_FLAGS", FAST_XLA_FLAGS)
if _flags and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_flags}".strip()
# `jaxrl train` run by a test (in-process or as a subprocess) keeps its persistent
# compilation cache in a temporary folder of this test process, never in ~/.cache/jaxrl.
os.environ.setdefault("JAXRL_CACHE_DIR", tempfile.mkdtemp(prefix="jaxrl-test-cache-"))

# Modules whose tests take the longest (measured: `--durations`), longest first.
FIRST = (
    "test_mjx.py",
    "test_bench_report.py",
    "test_onpolicy.py",
    "test_offpolicy.py",
    "test_sweep_learners.py",
    "test_pqn.py",
    "test_dp_bench.py",
    "test_cli_structural.py",
    "test_evaluate.py",
    "test_tabular_learning.py",
    "test_cli.py",
    "test_cli_results.py",
    "test_multihost.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(FIRST)))  # stable: file order kept


@pytest.fixture(autouse=True)
def _jax_config_restored():
    """Every test leaves JAX's configuration as it found it (an in-process ``jaxrl train``
    points the persistent compilation cache at ``~/.cache/jaxrl/jax``, or switches it off)."""
    with restored_jax_config():
        yield
