"""jaxrl.sweep: named axes, batch invariance, chunking, sharding, validation; jaxrl.stats."""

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
from jaxrl.stats import aggregate, bootstrap_ci, iqm
from jaxrl.sweep import config_fn, plan_sweep, run_sweep
from jaxrl.training import Trainer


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
    for k in range(4):
        key = jax.random.fold_in(jax.random.key(3), k)
        alone = jax.jit(make_toy(NoisyConfig(rate=0.5, scale=2.0)))(key)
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
    with pytest.raises(ValueError, match="must be numeric"):
        run_sweep(fn, {"name": [1.0]}, 2)
    with pytest.raises(ValueError, match="num_seeds"):
        run_sweep(fn, GRID, 0)


def test_sharded_over_four_cpu_devices_equals_one_device():
    code = textwrap.dedent(
        """
        import numpy as np, jax
        from tests.test_sweep import make_toy, NoisyConfig, GRID
        from jaxrl.sweep import config_fn, run_sweep
        assert len(jax.devices()) == 4
        fn = config_fn(make_toy, NoisyConfig())
        sharded = run_sweep(fn, GRID, num_seeds=6, chunk_size=8)
        single = run_sweep(fn, GRID, num_seeds=6, devices=jax.devices()[:1])
        np.testing.assert_array_equal(sharded.values, single.values)
        print("OK", sharded.values.shape)
        """
    )
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu"
    )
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
    lo, hi = bootstrap_ci(np.array([[1.0, np.nan, 3.0]]), axis=1)
    assert 1.0 <= lo[0] <= hi[0] <= 3.0
