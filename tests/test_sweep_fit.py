"""Memory-fitted chunk sizes (``chunk_size=None``) in :func:`jaxrl.workflow.sweep.run_sweep`:
the programs measured are the programs that run (one compilation per structural group, no
probe compiled apart), a chunk too large for the device memory shrinks, and the results equal
an explicit chunk size bit for bit (the toy sweep is elementwise, so every batch size gives
the same numbers)."""

import dataclasses
import logging

import jax
import numpy as np
import pytest

from jaxrl.workflow.sweep import config_fn, plan_sweep, run, run_sweep


@dataclasses.dataclass(frozen=True)
class Toy:
    rate: float = 0.1
    width: int = 2  # structural: one program per width


def make_toy(config: Toy):
    return lambda key: jax.random.normal(key, (config.width,)) * config.rate


GRID = {"rate": [0.1, 0.5], "width": [1, 2]}
FN = config_fn(make_toy, Toy())


def _compiles(caplog, call):
    """``(result of call(), names of the XLA compilations it logged)``."""
    before = jax.config.jax_log_compiles
    jax.config.update("jax_log_compiles", True)
    try:
        with caplog.at_level(logging.WARNING):
            caplog.clear()
            out = call()
    finally:
        jax.config.update("jax_log_compiles", before)
    names = [r.getMessage() for r in caplog.records if "Finished XLA compilation" in r.getMessage()]
    return out, names


def test_auto_chunk_compiles_each_group_once_and_equals_explicit(caplog):
    explicit = run_sweep(FN, GRID, num_seeds=3, base_seed=4, chunk_size=1000)
    auto, names = _compiles(caplog, lambda: run_sweep(FN, GRID, num_seeds=3, base_seed=4))
    batched = [n for n in names if "one_flagged" in n]
    assert len(batched) == 2, names  # two widths, one compilation each: no memory probe
    np.testing.assert_array_equal(np.asarray(auto.values), np.asarray(explicit.values))


def test_chunk_shrinks_when_memory_is_short(monkeypatch):
    full = run_sweep(FN, GRID, num_seeds=3, chunk_size=1000)
    assert plan_sweep(FN, GRID, num_seeds=3).chunk_size == 6  # the largest group fits
    monkeypatch.setattr(run, "_device_memory", lambda device: 1)  # nothing fits
    assert plan_sweep(FN, GRID, num_seeds=3).chunk_size == jax.device_count()
    small = run_sweep(FN, GRID, num_seeds=3)
    np.testing.assert_array_equal(np.asarray(small.values), np.asarray(full.values))


def test_completed_chunks_need_their_chunk_size():
    with pytest.raises(ValueError, match="pass chunk_size"):
        run_sweep(FN, GRID, num_seeds=3, completed={0: None})
