"""Suite-wide set-up: XLA:CPU compiles fast, and the longest tests start first.

* Almost all of the suite's time is XLA compilation of small programs that then run for
  milliseconds. The suite compiles with the GPU report's ``--quick`` flags
  (``experiments.bench.common.QUICK_XLA_FLAGS``): ``--xla_backend_optimization_level=0`` and
  ``--xla_llvm_disable_expensive_passes=true`` (LLVM -O0, no expensive passes, for the
  generated CPU code), ``--xla_cpu_use_fusion_emitters=false`` (XLA:CPU's older loop-fusion
  code generator instead of its default fusion emitters) and
  ``--xla_cpu_parallel_codegen_split_count=1`` (one LLVM module per program: the two test
  workers already keep both cores busy). Measured on 2 cores: -O0 cut the suite's CPU time
  by about a third; beside it the older emitters took the summed test time from 868 s to
  608 s, and the last two flags 7-15% more off the deep-RL files. The flags go into ``XLA_FLAGS`` before JAX's CPU backend
  starts, and into ``JAXRL_TEST_XLA_FLAGS`` so that tests that launch subprocesses with their
  own ``XLA_FLAGS`` pass them on (same compiler, same results). Set
  ``JAXRL_TEST_XLA_FLAGS=""`` (empty) to run the suite with XLA's default options.
* Those flags are XLA:CPU's, and a CUDA jaxlib aborts at start-up on them: they are set
  only where the suite's backend (``tests.jax_config.suite_backend``, found once without
  starting JAX here; ``JAXRL_TEST_BACKEND`` passes it to the workers) is the CPU. On a GPU the
  suite compiles with XLA's defaults, and every process (xdist workers, CLI subprocesses)
  allocates GPU memory as it needs it (``XLA_PYTHON_CLIENT_PREALLOCATE=false``). Tests of a
  CPU-only mechanism are marked ``only_on_cpu`` and skipped elsewhere with the reason.
* Lowered programs carry no Python tracebacks in their MLIR locations
  (``JAX_INCLUDE_FULL_TRACEBACKS_IN_LOCATIONS=0``, ``JAX_TRACEBACK_IN_LOCATIONS_LIMIT=0``):
  debug metadata only, a few percent of the tracing and lowering time.
* A few bit-for-bit claims hold for XLA:CPU's default fusion emitters only: a segmented run
  against the fused one (the two programs fuse the same arithmetic differently), and an
  observation against the state it was read from. Under the older code generator they can
  differ in the last bit. Those tests are marked ``default_emitters``: everything they
  compile is compiled with the default fusion emitters (a per-compilation option, the other
  flags unchanged), and JAX's in-memory caches are cleared around them so that none of their
  programs comes from a compilation made under the other generator.
* ``JAXRL_CACHE_DIR`` points at a temporary folder per test process, so the CLI runs of the
  tests never read or write the user's compilation cache.
* ``pytest -n 2 --dist loadgroup`` hands tests out in collection order, so modules with the
  longest tests are collected first: the end of the run is short tests spread over both
  workers instead of one worker finishing an MJX compile alone. The tests of a module that
  read one of its module-scoped fixtures (a training run compiled once for several tests) form
  one ``xdist_group``, so that fixture is computed by one worker only.
"""

from __future__ import annotations

import os
import tempfile

import pytest

from experiments.bench.common import QUICK_XLA_FLAGS  # imports no JAX
from tests.jax_config import default_emitters, restored_jax_config, suite_backend

# The backend, found once by the controller; its workers and subprocesses inherit it.
BACKEND = os.environ.setdefault("JAXRL_TEST_BACKEND", suite_backend())
# CPU-only flags on the CPU only: a CUDA jaxlib aborts at start-up on an XLA:CPU flag.
_quick = QUICK_XLA_FLAGS if BACKEND == "cpu" else ""
_flags = os.environ.setdefault("JAXRL_TEST_XLA_FLAGS", _quick)  # one set for both
if BACKEND == "gpu":
    # Several test processes (xdist workers, CLI subprocesses) share one GPU: each takes
    # memory as it needs it instead of reserving 75% of the device at start-up.
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
if _flags and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_flags}".strip()
# MLIR locations without Python tracebacks (debug metadata of the lowered programs only;
# errors keep theirs): about 4% less time tracing and lowering. Subprocesses inherit it.
os.environ.setdefault("JAX_INCLUDE_FULL_TRACEBACKS_IN_LOCATIONS", "0")
os.environ.setdefault("JAX_TRACEBACK_IN_LOCATIONS_LIMIT", "0")
# `jaxrl train` run by a test (in-process or as a subprocess) keeps its persistent
# compilation cache in a temporary folder of this test process, never in ~/.cache/jaxrl.
os.environ.setdefault("JAXRL_CACHE_DIR", tempfile.mkdtemp(prefix="jaxrl-test-cache-"))

# Modules whose tests take the longest (measured: `--durations`), longest first.
FIRST = (
    "test_cli_mjx.py",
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
    for item in items:
        if _uses_a_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.path.stem))


def _uses_a_module_fixture(item) -> bool:
    """Whether the test reads a module-scoped fixture of its own module (a training run, a
    run directory): under ``--dist loadgroup`` the tests of one module that do share one
    worker, so the fixture is computed once instead of once per worker."""
    module = item.nodeid.split("::")[0]
    info = getattr(item, "_fixtureinfo", None)
    defs = info.name2fixturedefs.values() if info is not None else ()
    return any(d[-1].scope == "module" and d[-1].baseid == module for d in defs if d)


@pytest.fixture(autouse=True)
def _jax_config_restored():
    """Every test leaves JAX's configuration as it found it (an in-process ``jaxrl train``
    points the persistent compilation cache at ``~/.cache/jaxrl/jax``, or switches it off)."""
    with restored_jax_config():
        yield


@pytest.fixture(autouse=True)
def _default_emitters_where_marked(request):
    """Tests marked ``default_emitters`` compile with XLA's default fusion emitters when the
    suite's flags switched them off (see the module docstring)."""
    marked = request.node.get_closest_marker("default_emitters") is not None
    if not marked or "xla_cpu_use_fusion_emitters=false" not in os.environ.get("XLA_FLAGS", ""):
        yield
        return
    with default_emitters():
        yield
