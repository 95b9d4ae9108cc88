"""jaxrl.workflow.sweep: named axes, batch invariance, chunking, sharding, validation, segmented
execution with progress callbacks; jaxrl.workflow.stats."""

import dataclasses
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl.config import check_range
from jaxrl.training import Trainer
from jaxrl.workflow.stats import aggregate, bootstrap_ci, iqm
from jaxrl.workflow.sweep import SegmentedSweep, config_fn, plan_sweep, run_sweep


@dataclasses.dataclass(frozen=True)
class NoisyConfig:
    rate: float = 0.5
    scale: float = 1.0
    num_updates: int = 5
    name: str = "toy"

    def __post_init__(self):
        check_range("rate", self.rate, 0.0, 1.0)


def make_toy(config: NoisyConfig) -> Trainer:
    """A stochastic 'learner': x <- (1 - rate) x + scale * noise, every update."""

    def init(key):
        return {"x": jnp.zeros(()), "key": key}

    def update(carry):
        key, sub = jax.random.split(carry["key"])
        x = (1 - config.rate) * carry["x"] + config.scale * jax.random.normal(sub)
        return {"x": x, "key": key}, {"x": x, "env_steps": jnp.int32(1)}

    return Trainer(init, update, config.num_updates, finalize=lambda c, m: m["x"])


GRID = {"rate": [0.1, 0.5, 0.9], "scale": [1.0, 2.0]}


def test_axes_shapes_and_seed_alone():
    fn = config_fn(make_toy, NoisyConfig())
    res = run_sweep(fn, GRID, num_seeds=4, base_seed=3)
    assert res.axes == ("rate", "scale", "seed")
    assert res.values.shape == (3, 2, 4, 5)
    np.testing.assert_allclose(res.coords["rate"], [0.1, 0.5, 0.9])
    # Seed k at point (rate 0.5, scale 2) equals that seed trained alone.
    run_alone = jax.jit(make_toy(NoisyConfig(rate=0.5, scale=2.0)))  # one compile, 4 seeds
    for k in range(4):
        alone = run_alone(jax.random.fold_in(jax.random.key(3), k))
        np.testing.assert_array_equal(res.values[1, 1, k], np.asarray(alone))
    np.testing.assert_array_equal(res.select(rate=0.5, scale=2.0), res.values[1, 1])
    # Common random numbers: the same seed sees the same noise at every point.
    np.testing.assert_allclose(res.values[0, 1, 2, 0], 2 * res.values[0, 0, 2, 0], rtol=1e-6)


def test_chunked_equals_unchunked():
    fn = config_fn(make_toy, NoisyConfig())
    full = run_sweep(fn, GRID, num_seeds=5, chunk_size=1000)
    assert plan_sweep(fn, GRID, 5, chunk_size=7).num_chunks == 5  # 30 runs, padded last chunk
    chunked = run_sweep(fn, GRID, num_seeds=5, chunk_size=7)
    np.testing.assert_array_equal(full.values, chunked.values)


def test_auto_chunk_size_fits_everything_small():
    fn = config_fn(make_toy, NoisyConfig())
    plan = plan_sweep(fn, GRID, num_seeds=8)
    assert plan.chunk_size == plan.total == 48


def test_resume_skips_completed_chunks():
    fn = config_fn(make_toy, NoisyConfig())
    seen = []
    first = run_sweep(fn, GRID, 5, chunk_size=8, on_chunk=lambda c, out: seen.append((c, out)))
    assert [c for c, _ in seen] == [0, 1, 2, 3]
    calls = []
    resumed = run_sweep(
        fn, GRID, 5, chunk_size=8, completed=dict(seen[:3]), on_chunk=lambda c, o: calls.append(c)
    )
    assert calls == [3]
    np.testing.assert_array_equal(first.values, resumed.values)


def test_grid_validation_errors():
    fn = config_fn(make_toy, NoisyConfig())
    with pytest.raises(ValueError, match="rate must be in"):
        run_sweep(fn, {"rate": [0.5, 1.5]}, 2)
    with pytest.raises(ValueError, match="'learning_rate' is not a field"):
        run_sweep(fn, {"learning_rate": [0.1]}, 2)
    with pytest.raises(ValueError, match="must be str"):
        run_sweep(fn, {"name": [1.0]}, 2)
    with pytest.raises(ValueError, match="num_seeds"):
        run_sweep(fn, GRID, 0)


def _segmented_values(seg, segment_lengths):
    """Run every chunk of ``seg`` in segments of the given lengths; finalize -> values."""
    outs = []
    for c, _ in seg.plan.chunk_slices():
        inputs = seg.inputs(c)
        carry, parts, start = seg.init(inputs), [], 0
        for length in segment_lengths:
            carry, m = seg.run(carry, inputs, start, length)
            parts.append(m)
            start += length
        metrics = {k: jnp.concatenate([p[k] for p in parts], axis=1) for k in parts[0]}
        outs.append(np.asarray(seg.finalize(carry, metrics, inputs))[: inputs.num_valid])
    return np.concatenate(outs).reshape(seg.plan.shape + outs[0].shape[1:])


@pytest.fixture(scope="module")
def fused7():
    """run_sweep of 7 updates, GRID x 3 seeds: the reference for segmented runs."""
    return run_sweep(config_fn(make_toy, NoisyConfig(num_updates=7)), GRID, num_seeds=3).values


def test_segmented_sweep_equals_fused_sweep(fused7):
    ref = fused7
    seg = SegmentedSweep(make_toy, NoisyConfig(num_updates=7), GRID, num_seeds=3, chunk_size=4)
    assert seg.plan.num_chunks == 5 and seg.num_updates == 7  # 18 runs: the last chunk padded
    np.testing.assert_array_equal(_segmented_values(seg, [3, 3, 1]), ref)
    inputs = seg.inputs(4)
    assert inputs.num_valid == 2 and list(np.asarray(inputs.valid)) == [True, True, False, False]
    _, fused = seg.run_fused(inputs)
    np.testing.assert_array_equal(np.asarray(fused["x"])[:2], ref.reshape(18, 7)[16:])
    with pytest.raises(ValueError, match="outside"):
        seg.run(seg.init(inputs), inputs, 5, 3)


def make_toy_with_return(config: NoisyConfig) -> Trainer:
    """The toy, also reporting x as ``episode_return``."""
    toy = make_toy(config)

    def update(carry):
        carry, m = toy.update(carry)
        return carry, {**m, "episode_return": m["x"]}

    return dataclasses.replace(toy, update=update)


def test_segmented_progress_fires_once_per_interval_with_batch_means():
    calls = []
    seg = SegmentedSweep(
        make_toy_with_return,
        NoisyConfig(num_updates=7),
        {"rate": [0.5]},
        num_seeds=3,
        chunk_size=4,
        progress=lambda *a: calls.append(tuple(float(x) for x in a)),
        progress_interval=3,
    )
    inputs = seg.inputs(0)  # 3 runs + 1 padding run
    carry, m = seg.run(seg.init(inputs), inputs, 0, 4)
    carry, m2 = seg.run(carry, inputs, 4, 3)
    jax.effects_barrier()
    assert [c[0] for c in sorted(calls)] == [3, 6, 7]  # every 3 updates and the last, once each
    x = np.concatenate([np.asarray(m["x"]), np.asarray(m2["x"])], 1)[:3]  # real runs only
    got = sorted(calls)
    np.testing.assert_allclose([g[2] for g in got], x[:, [2, 5, 6]].mean(0), rtol=1e-6)
    assert all(g[1] == 1.0 for g in got)  # mean env_steps per run


def test_fit_chunk_size_shrinks_to_fit_and_keeps_results(fused7):
    seg = SegmentedSweep(make_toy, NoisyConfig(num_updates=7), GRID, num_seeds=3)
    assert seg.plan.chunk_size == 18  # chunk_size=None starts with every run in one chunk
    assert seg.fit_chunk_size(7, memory_fraction=1e-12) == 1  # nothing fits: one per device
    np.testing.assert_array_equal(_segmented_values(seg, [7]), fused7)


def test_sharded_over_four_cpu_devices_equals_one_device():
    code = textwrap.dedent(
        """
        import numpy as np, jax
        from tests.test_sweep import make_toy, NoisyConfig, GRID
        from jaxrl.workflow.sweep import config_fn, run_sweep
        assert len(jax.devices()) == 4
        fn = config_fn(make_toy, NoisyConfig())
        sharded = run_sweep(fn, GRID, num_seeds=6, chunk_size=8)
        single = run_sweep(fn, GRID, num_seeds=6, devices=jax.devices()[:1])
        np.testing.assert_array_equal(sharded.values, single.values)
        from jaxrl.workflow.sweep import SegmentedSweep
        calls = []
        seg = SegmentedSweep(make_toy, NoisyConfig(), GRID, num_seeds=6, chunk_size=8,
                             progress=lambda *a: calls.append(int(a[0])), progress_interval=2)
        assert seg.sharding.mesh.devices.size == 4 and seg.plan.chunk_size == 8
        inputs = seg.inputs(2)
        carry, m = seg.run(seg.init(inputs), inputs, 0, 5)
        jax.effects_barrier()
        assert sorted(calls) == [2, 4, 5], calls  # once per update, not per device or run
        np.testing.assert_array_equal(np.asarray(m["x"])[:2], single.values.reshape(36, 5)[16:18])
        print("OK", sharded.values.shape)
        """
    )
    flags = f"{os.environ.get('JAXRL_TEST_XLA_FLAGS', '')} --xla_force_host_platform_device_count=4"
    env = dict(os.environ, XLA_FLAGS=flags.strip(), JAX_PLATFORMS="cpu")  # conftest's flags too
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "OK (3, 2, 6, 5)" in out.stdout


def test_stats_against_numpy():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 50))
    agg = aggregate(x, axis=1)
    np.testing.assert_allclose(agg.mean, x.mean(1))
    np.testing.assert_allclose(agg.stderr, x.std(1, ddof=1) / np.sqrt(50))
    assert np.all(agg.ci_low < agg.mean) and np.all(agg.mean < agg.ci_high)
    # 95% bootstrap CI is close to mean +- 1.96 se for normal data.
    np.testing.assert_allclose(agg.ci_high - agg.ci_low, 2 * 1.96 * agg.stderr, rtol=0.2)
    # IQM of 1..8: keeps 3..6 (25th pct 2.75, 75th 6.25) -> 4.5; robust to an outlier.
    assert iqm(np.array([1, 2, 3, 4, 5, 6, 7, 1000.0])) == pytest.approx(4.5)
    # The 25%-trimmed mean (scipy's trim_mean); with 2 seeds nothing is trimmed.
    assert iqm(np.array([1.0, 3.0])) == pytest.approx(2.0)
    y = rng.normal(size=(4, 13))
    np.testing.assert_allclose(iqm(y, axis=1), [np.sort(r)[3:10].mean() for r in y])
    lo, hi = bootstrap_ci(np.array([[1.0, np.nan, 3.0]]), axis=1)
    assert 1.0 <= lo[0] <= hi[0] <= 3.0
