"""The suite's compiler set-up (``tests/conftest.py``): the flags reach XLA, lowered programs
carry no tracebacks, and the ``default_emitters`` marker reaches every compilation of a marked
test."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import pytest
from jax._src import compiler

from tests.jax_config import DEFAULT_EMITTERS, default_emitters, only_on_cpu, suite_backend

XLA_CPU = "XLA:CPU's fusion emitters (a CPU compiler option)"


def _overrides() -> dict:
    return dict(compiler.get_compile_options(num_replicas=1, num_partitions=1).env_option_overrides)


def test_suite_flags_are_in_xla_flags():
    flags = os.environ.get("JAXRL_TEST_XLA_FLAGS", "")
    assert flags == "" or flags in os.environ.get("XLA_FLAGS", "")


def test_backend_found_before_jax_started_is_jax_s_backend():
    """conftest chose the XLA flags by this backend (CPU flags on the CPU only)."""
    assert suite_backend() == jax.default_backend()
    if jax.default_backend() != "cpu":
        assert "xla_cpu" not in os.environ.get("XLA_FLAGS", "")
        assert os.environ.get("XLA_PYTHON_CLIENT_PREALLOCATE") == "false"


def test_lowered_programs_carry_no_tracebacks():
    assert not jax.config.jax_include_full_tracebacks_in_locations
    assert jax.config.jax_traceback_in_locations_limit == 0


@only_on_cpu(XLA_CPU)
def test_default_emitters_reaches_each_compilation_and_is_undone():
    assert "xla_cpu_use_fusion_emitters" not in _overrides()
    with default_emitters():
        assert _overrides().items() >= DEFAULT_EMITTERS.items()
        own = {"xla_cpu_use_fusion_emitters": False}  # a jit's own options win
        options = compiler.get_compile_options(1, 1, env_options_overrides=own)
        assert dict(options.env_option_overrides) == own
        assert jax.jit(lambda x: x + 1)(jnp.float32(1)) == 2
    assert "xla_cpu_use_fusion_emitters" not in _overrides()


@pytest.mark.default_emitters
def test_a_marked_test_compiles_with_default_emitters():
    expected = "xla_cpu_use_fusion_emitters=false" in os.environ.get("XLA_FLAGS", "")
    assert ("xla_cpu_use_fusion_emitters" in _overrides()) == expected
