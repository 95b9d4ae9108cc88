"""The driver's host work behind the device: threaded checkpoint saves, one fetch per segment,
orbax kept out of start-up; the ``workflow`` benchmark's bookkeeping."""

import dataclasses
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.bench import workflow
from jaxrl.cli.segments import fetch
from jaxrl.workflow.checkpoint import Checkpointer
from jaxrl.workflow.sweep import to_host


def _carry():
    return {"w": jnp.arange(6.0).reshape(2, 3), "key": jax.random.split(jax.random.key(3), 2)}


def test_async_save_returns_before_orbax_blocks_and_wait_finishes_it(tmp_path):
    ckpt = Checkpointer(tmp_path / "c", max_to_keep=2, asynchronous=True)
    real = ckpt._manager.save

    def slow_save(*args, **kwargs):  # orbax's blocking part, made slow
        time.sleep(2.0)
        return real(*args, **kwargs)

    ckpt._manager.save = slow_save
    carry = _carry()
    t = time.perf_counter()
    ckpt.save(4, carry, {"r": np.ones((2, 4))}, {"updates_done": 4})
    assert time.perf_counter() - t < 1.0  # the caller does not wait for orbax (2 s)
    assert ckpt.busy()
    ckpt.wait()
    assert not ckpt.busy()
    assert ckpt.steps() == [4]
    got, history, meta = ckpt.restore(jax.eval_shape(lambda: carry))
    np.testing.assert_array_equal(got["w"], carry["w"])
    np.testing.assert_array_equal(
        jax.random.key_data(got["key"]), jax.random.key_data(carry["key"])
    )
    np.testing.assert_array_equal(history["r"], np.ones((2, 4)))
    assert meta == {"updates_done": 4}
    ckpt.close()


def test_async_save_error_is_raised_by_wait(tmp_path):
    ckpt = Checkpointer(tmp_path / "c", asynchronous=True)

    def broken(*args, **kwargs):
        raise OSError("disk full")

    ckpt._manager.save = broken
    ckpt.save(1, _carry(), {}, {})  # returns: the error comes from the worker thread
    with pytest.raises(OSError, match="disk full"):
        ckpt.wait()
    ckpt.wait()  # raised once
    ckpt.close()


def test_fetch_matches_to_host_leaf_by_leaf():
    metrics = {
        "ret": jnp.arange(8.0).reshape(2, 4),
        "done": jnp.array([[True, False], [False, True]]),
        "key": jax.random.split(jax.random.key(0), 2),
    }
    got = fetch(metrics)  # key leaf: through to_host
    assert set(got) == set(metrics)
    for k, v in metrics.items():
        assert isinstance(got[k], np.ndarray)
        np.testing.assert_array_equal(got[k], to_host(v))
    plain = fetch({k: v for k, v in metrics.items() if k != "key"})  # one device_get
    np.testing.assert_array_equal(plain["ret"], np.arange(8.0).reshape(2, 4))
    assert plain["done"].dtype == bool


def test_start_up_modules_do_not_import_orbax():
    code = (
        "import sys, jaxrl.cli.train, jaxrl.cli.preflight, jaxrl.workflow.checkpoint as c, jax\n"
        "jax.eval_shape(c.to_storable, {'k': jax.random.key(0)})\n"
        "assert 'orbax.checkpoint' not in sys.modules, 'orbax imported at start-up'\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]


def _rows():
    fused = {"key": "fused", "run_s": 2.0}
    main = {"key": "segments_progress", "run_s": 2.1, "checkpoint_s": 0.06}
    ckpt = {
        "key": "segments_progress_checkpoints",
        "run_s": 2.54,
        "checkpoint_s": 0.2,
        "checkpoints_written": 5,
        "num_updates": 240,
        "segment_updates": 24,
    }
    for r in (main,):
        r["run_s_no_ckpt_s"] = r["run_s"] - r["checkpoint_s"]
    return [fused, main, ckpt]


def test_overhead_excludes_the_final_checkpoint_and_checkpoint_cost_is_apart():
    rows = _rows()
    for r in rows:
        r.setdefault("env_steps", 100.0)
    workflow._overheads(rows)
    assert rows[1]["overhead_pct"] == pytest.approx(5.0)  # 2.1 / 2.0
    assert rows[1]["overhead_no_ckpt_pct"] == pytest.approx(2.0)  # (2.1 - 0.06) / 2.0
    ck = workflow.checkpoint_cost(rows)
    assert ck["extra_run_s"] == pytest.approx(0.5)  # 2.54 - 2.04
    assert ck["per_checkpoint_s"] == pytest.approx(0.1)
    assert ck["pct_of_fused"] == pytest.approx(25.0)
    assert ck["segments"] == 10
    t = workflow.targets({"steady_state": rows, "checkpoints": ck})
    assert t["workflow_overhead"]["value"] == pytest.approx(2.0)
    assert t["workflow_overhead"]["status"] == "met"
    assert t["workflow_relaunch"]["status"] == "pending"
    assert t["workflow_checkpoints"]["value"] == pytest.approx(25.0)


def test_measure_saves_the_launches_before_the_steady_state(monkeypatch):
    la = {"first": {}, "second": {}, "speedup": 6.0, "compile_phase_speedup": 9.0}
    monkeypatch.setattr(workflow, "launches", lambda args: la)
    monkeypatch.setattr(workflow, "print_launches", lambda la: None)

    def steady(args, on_row):
        raise TimeoutError("out of time")

    monkeypatch.setattr(workflow, "steady_state", steady)
    saved = []
    with pytest.raises(TimeoutError):
        workflow.measure(workflow.QUICK, lambda r: saved.append(dict(r)))
    assert len(saved) == 1 and saved[0]["partial"] and saved[0]["complete"] is False
    assert saved[0]["launches"] is la
    assert saved[0]["targets"]["workflow_relaunch"]["status"] == "met"
    assert saved[0]["targets"]["workflow_overhead"]["status"] == "pending"


def test_abstract_carry_comes_from_the_compiled_init_program():
    from jaxrl.training import Trainer
    from jaxrl.workflow.sweep import SegmentedSweep

    traces = []

    @dataclasses.dataclass(frozen=True)
    class Config:
        rate: float = 0.5
        num_updates: int = 4

    def make(config):
        def init(key):
            traces.append(1)  # runs once per trace of init
            return {"x": jnp.zeros(()), "key": key}

        def update(c):
            key, sub = jax.random.split(c["key"])
            x = (1 - config.rate) * c["x"] + jax.random.normal(sub)
            return {"x": x, "key": key}, {"x": x}

        return Trainer(init, update, config.num_updates)

    seg = SegmentedSweep(make, Config(), {"rate": [0.1, 0.9]}, num_seeds=2, chunk_size=4)
    seg.fit_chunk_size(2)  # compiles init and the 2-update segment
    inputs = seg.inputs(0)
    before = len(traces)
    got = seg.abstract_carry(inputs)
    carry = seg.init(inputs)
    assert len(traces) == before  # neither traced init again
    want = jax.eval_shape(lambda: carry)
    assert jax.tree.map(lambda a: (a.shape, a.dtype), got) == jax.tree.map(
        lambda a: (a.shape, a.dtype), want
    )
    assert all(a.sharding == seg.sharding for a in jax.tree.leaves(got))
