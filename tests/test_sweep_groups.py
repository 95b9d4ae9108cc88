"""jaxrl.workflow.sweep with structural grid fields (toy learners: cheap, bit-exact): groups, chunks
across groups, padding and mask, exact ``select``, typed keys in outputs, divergence."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl.config import check_range
from jaxrl.training import Program, Trainer
from jaxrl.workflow.stats import aggregate
from jaxrl.workflow.sweep import (
    SegmentedSweep,
    config_fn,
    is_numeric_field,
    plan_sweep,
    run_sweep,
    to_host,
    validate_grid,
)


@dataclasses.dataclass(frozen=True)
class ShapeConfig:
    rate: float = 0.5  # numeric
    growth: float = 1.0  # numeric: x *= growth each update (1e30 overflows: divergence)
    width: int = 2  # structural: parameters [width]
    num_updates: int = 3  # structural: metrics [num_updates]
    mode: str = "add"  # structural
    sizes: tuple[int, ...] = (4,)  # structural (like hidden_sizes)

    def __post_init__(self):
        check_range("rate", self.rate, 0.0, 1.0)


def _toy_init(config: ShapeConfig, key):
    return {"x": jnp.zeros(config.width), "key": key}


def _toy_update(config: ShapeConfig, carry):
    key, sub = jax.random.split(carry["key"])
    noise = jax.random.normal(sub, (config.width,)) * sum(config.sizes)
    x = carry["x"] * (1 - config.rate) + (noise if config.mode == "add" else -noise)
    x = x * config.growth
    metrics = {"x": x.sum(), "loss": jnp.sum(x * x), "env_steps": jnp.int32(1)}
    return {"x": x, "key": key}, metrics


def make_shape_toy(config: ShapeConfig) -> Trainer:
    """x [width] <- growth * ((1 - rate) x + noise); carry holds a typed key. A Program: the
    sweeps build it once per group and pass rate and growth as arguments (``tests/test_sweep``'s
    toy is made of closures: sweeps rebuild it inside the trace)."""
    program = Program(_toy_init, _toy_update)
    return Trainer.from_program(program, config, config.num_updates, params=lambda c: c["x"])


@functools.cache
def _jitted(structure: ShapeConfig):
    """One compiled program per structural configuration: ``rate`` (numeric) is an argument,
    so its values and the seeds reuse it."""
    return jax.jit(lambda rate, key: make_shape_toy(dataclasses.replace(structure, rate=rate))(key))


def alone(config: ShapeConfig, k: int, base_seed: int = 0):
    structure = dataclasses.replace(config, rate=ShapeConfig.rate)
    return _jitted(structure)(config.rate, jax.random.fold_in(jax.random.key(base_seed), k))


FN = config_fn(make_shape_toy, ShapeConfig())


def test_field_rule_float_numeric_everything_else_structural():
    c = ShapeConfig()
    assert is_numeric_field(c, "rate", [0.1]) and is_numeric_field(c, "growth", [1, 2])
    for name, values in [("width", [1]), ("num_updates", [2]), ("mode", ["add"])]:
        assert not is_numeric_field(c, name, values)
    assert not is_numeric_field(c, "sizes", [(4,)])
    plan = plan_sweep(FN, {"rate": [0.1], "width": [1, 2], "mode": ["add", "sub"]}, 1, chunk_size=1)
    assert plan.structural == ("width", "mode") and plan.numeric == ("rate",)
    assert plan.groups == [
        {"width": 1, "mode": "add"},
        {"width": 1, "mode": "sub"},
        {"width": 2, "mode": "add"},
        {"width": 2, "mode": "sub"},
    ]


def test_validate_grid_checks_structural_types_before_compiling():
    c = ShapeConfig()
    validate_grid(c, {"sizes": [(4,), [8, 8]], "width": [1, 3], "mode": ["add"]})
    with pytest.raises(ValueError, match="'width' must be int"):
        validate_grid(c, {"width": [1.5]})
    with pytest.raises(ValueError, match="'sizes' must be tuple"):
        validate_grid(c, {"sizes": [4]})
    with pytest.raises(ValueError, match="'mode' must be str"):
        validate_grid(c, {"mode": [1.0]})
    with pytest.raises(ValueError, match="'rate' is numeric"):
        validate_grid(c, {"rate": ["fast"]})
    with pytest.raises(ValueError, match="rate must be in"):
        validate_grid(c, {"rate": [0.5, 2.0], "width": [1, 2]})


def test_structural_grid_each_point_equals_the_point_alone():
    # The structural field is second: the groups interleave in point-major order.
    grid = {"rate": [0.1, 0.5], "num_updates": [2, 4], "width": [1, 3]}
    res = run_sweep(FN, grid, num_seeds=2, chunk_size=3)
    carry, metrics = res.values
    x, key = carry["x"], carry["key"]
    assert x.shape == (2, 2, 2, 2, 3) and metrics["x"].shape == (2, 2, 2, 2, 4)
    assert key.dtype == np.uint32  # typed keys come back as key data
    mx, mm = res.mask[0]["x"], res.mask[1]
    for i, rate in enumerate(grid["rate"]):
        for j, u in enumerate(grid["num_updates"]):
            for w_i, w in enumerate(grid["width"]):
                for k in range(2):
                    ac, am = alone(ShapeConfig(rate=rate, num_updates=u, width=w), k)
                    ax, akey = ac["x"], ac["key"]
                    np.testing.assert_array_equal(x[i, j, w_i, k, :w], ax)  # bit for bit
                    assert np.isnan(x[i, j, w_i, k, w:]).all()
                    assert mx[i, j, w_i, k].tolist() == [True] * w + [False] * (3 - w)
                    np.testing.assert_array_equal(metrics["x"][i, j, w_i, k, :u], am["x"])
                    assert np.isnan(metrics["x"][i, j, w_i, k, u:]).all()
                    assert (metrics["env_steps"][i, j, w_i, k, u:] == 0).all()  # ints: 0
                    assert mm["x"][i, j, w_i, k].tolist() == [True] * u + [False] * (4 - u)
                    np.testing.assert_array_equal(key[i, j, w_i, k], jax.random.key_data(akey))
    assert not res.diverged.any() and res.diverged.shape == (2, 2, 2, 2)
    got = res.select(rate=0.5, num_updates=4, width=1)
    np.testing.assert_array_equal(got[0]["x"], x[1, 1, 0])


def test_plan_chunks_never_straddle_groups_and_cover_every_run_once():
    grid = {"rate": [0.1, 0.5, 0.9], "num_updates": [2, 4]}
    plan = plan_sweep(FN, grid, num_seeds=5, chunk_size=4)
    assert plan.total == 30 and len(plan.groups) == 2
    assert plan.num_chunks == 8  # 15 runs per group -> 4 chunks each (last one padded)
    group_of_run = np.repeat(plan.point_group, 5)
    seen = []
    for c, sl in plan.chunk_slices():
        runs = plan.chunk_runs(c)
        assert (group_of_run[runs] == plan.group_of_chunk(c)).all()
        np.testing.assert_array_equal(plan.order[sl], runs)
        seen.extend(runs)
    assert sorted(seen) == list(range(30))
    assert [plan.group_of_chunk(c) for c in range(8)] == [0] * 4 + [1] * 4
    # Point-major: group 0 (num_updates=2) holds points 0, 2, 4 -> runs 0-4, 10-14, 20-24.
    np.testing.assert_array_equal(plan.chunk_runs(1), [4, 10, 11, 12])
    one = plan_sweep(FN, {"rate": [0.1, 0.5]}, num_seeds=3, chunk_size=4)
    assert [sl for _, sl in one.chunk_slices()] == [slice(0, 4), slice(4, 6)]  # as before


def _segmented(seg, lengths_of):
    """Every chunk in segments (``lengths_of(num_updates)``), finalized, in run order."""
    out = {}
    for c in range(seg.plan.num_chunks):
        inputs = seg.inputs(c)
        u = seg.chunk_num_updates(c)
        assert inputs.group == seg.group_of_chunk(c)
        np.testing.assert_array_equal(inputs.runs, seg.plan.chunk_runs(c))
        carry, parts, start = seg.init(inputs), [], 0
        for length in lengths_of(u):
            carry, m = seg.run(carry, inputs, start, length)
            parts.append(m)
            start += length
        metrics = {k: jnp.concatenate([p[k] for p in parts], axis=1) for k in parts[0]}
        assert metrics["nonfinite"].dtype == bool and metrics["nonfinite"].shape[1] == u
        final = seg.finalize(carry, metrics, inputs)
        for row, run in enumerate(inputs.runs):
            out[int(run)] = jax.tree.map(lambda x, r=row: to_host(x)[r], final)
    return out


RAGGED = {"rate": [0.1, 0.5], "num_updates": [3, 5]}


@pytest.fixture(scope="module")
def ragged_ref():
    """``run_sweep`` of RAGGED, 3 seeds: per-update ``x`` of every run, ``[12, 5]``."""
    return run_sweep(FN, RAGGED, num_seeds=3).values[1]["x"].reshape(12, 5)


def test_segmented_sweep_over_groups_equals_run_sweep(ragged_ref):
    seg = SegmentedSweep(make_shape_toy, ShapeConfig(), RAGGED, num_seeds=3, chunk_size=4)
    assert seg.groups == [{"num_updates": 3}, {"num_updates": 5}]
    assert seg.num_updates == 5 and seg.plan.num_chunks == 4  # 6 runs per group, chunk 4
    assert [seg.chunk_num_updates(c) for c in range(4)] == [3, 3, 5, 5]
    out = _segmented(seg, lambda u: [2, u - 2])
    flat_metrics = ragged_ref
    for run, (_, m) in out.items():
        u = len(m["x"])
        np.testing.assert_array_equal(m["x"], flat_metrics[run, :u])
        assert "nonfinite" not in m  # finalize gives the learner's own result
    with pytest.raises(ValueError, match="outside 0..3"):
        seg.run(seg.init(seg.inputs(0)), seg.inputs(0), 0, 5)
    _, fused = seg.run_fused(seg.inputs(3))
    np.testing.assert_array_equal(np.asarray(fused["x"])[:2], flat_metrics[[10, 11]])
    assert set(seg.compile_seconds) >= {"init[group0]", "segment2[group1]", "fused[group1]"}


def test_fit_chunk_size_over_groups_keeps_results(ragged_ref):
    seg = SegmentedSweep(make_shape_toy, ShapeConfig(), RAGGED, num_seeds=3)
    assert seg.plan.chunk_size == 6  # the largest group in one chunk
    assert seg.fit_chunk_size(4, memory_fraction=1e-12) == 1
    out = _segmented(seg, lambda u: [u])
    for run, (_, m) in out.items():
        np.testing.assert_array_equal(m["x"], ragged_ref[run, : len(m["x"])])


def test_select_matches_exactly_and_names_the_problem():
    res = run_sweep(FN, {"rate": [0.1, 0.5], "mode": ["add", "sub"]}, num_seeds=2)
    x = res.values[0]["x"]
    np.testing.assert_array_equal(res.select(rate=0.5, mode="sub")[0]["x"], x[1, 1])
    np.testing.assert_array_equal(res.select(rate=0.5 * (1 + 1e-12), mode="add")[0]["x"], x[1, 0])
    with pytest.raises(ValueError, match=r"rate=0.3 is not on the grid; its values: \[0.1, 0.5\]"):
        res.select(rate=0.3, mode="add")  # the old code returned the nearest point, 0.1
    with pytest.raises(ValueError, match="not on the grid"):
        res.select(rate=1000.0, mode="add")
    with pytest.raises(
        ValueError, match=r"Unknown sweep field\(s\) \['alpha'\].*\['rate', 'mode'\]"
    ):
        res.select(rate=0.1, mode="add", alpha=0.1)
    with pytest.raises(ValueError, match=r"missing \['mode'\]"):
        res.select(rate=0.1)
    with pytest.raises(ValueError, match="mode='mul' is not on the grid"):
        res.select(rate=0.1, mode="mul")


def test_divergence_flag_and_aggregate_excludes_diverged_runs():
    grid = {"growth": [1.0, 1e30]}  # x *= 1e30 per update: inf after two updates, then nan
    res = run_sweep(FN, grid, num_seeds=3)
    np.testing.assert_array_equal(res.diverged, [[False] * 3, [True] * 3])
    final = lambda v: v[1]["x"][..., 0]  # noqa: E731  finite at update 0 for every run
    agg = res.aggregate(final)
    np.testing.assert_array_equal(agg.num_diverged, [0, 3])
    np.testing.assert_array_equal(agg.count, [3, 0])
    assert np.isnan(agg.mean[1]) and np.isfinite(agg.mean[0])
    both = res.aggregate(final, include_diverged=True)
    assert both.count.tolist() == [3, 3] and both.num_diverged == 0
    np.testing.assert_allclose(both.mean[1], final(res.values)[1].mean())
    # SegmentedSweep: the per-update flag, False until the parameters overflow.
    seg = SegmentedSweep(make_shape_toy, ShapeConfig(), grid, num_seeds=3, chunk_size=6)
    inputs = seg.inputs(0)
    _, m = seg.run(seg.init(inputs), inputs, 0, 3)
    flags = np.asarray(m["nonfinite"])  # [6, 3]
    assert not flags[:3].any()
    x = np.asarray(res.values[0]["x"])[1]  # [3 seeds, width]
    assert flags[3:, -1].all() and not np.isfinite(x).all()


def test_nan_loss_alone_is_not_divergence():
    """Learners report NaN losses for updates without a gradient step (off-policy warm-up)."""

    def make(config):
        t = make_shape_toy(config)

        def update(carry):
            carry, m = t.update(carry)
            return carry, {**m, "loss": jnp.nan, "q_loss": jnp.inf * (config.growth > 2)}

        return dataclasses.replace(t, update=update)

    res = run_sweep(config_fn(make, ShapeConfig()), {"growth": [1.0, 3.0]}, num_seeds=2)
    np.testing.assert_array_equal(res.diverged, [[False, False], [True, True]])


def test_aggregate_diverged_argument():
    x = np.arange(12.0).reshape(2, 6)
    excl = np.zeros((2, 6), bool)
    excl[0, :2] = True
    agg = aggregate(x, axis=1, diverged=excl)
    np.testing.assert_allclose(agg.mean, [x[0, 2:].mean(), x[1].mean()])
    assert agg.num_diverged.tolist() == [2, 0] and agg.count.tolist() == [4, 6]
    assert aggregate(x, axis=1).num_diverged == 0


def test_groups_of_different_output_structure_fail_before_running():
    def make(config):
        t = make_shape_toy(config)
        layers = lambda c: {f"w{i}": c["x"] for i in range(len(config.sizes))}  # noqa: E731
        return dataclasses.replace(t, finalize=lambda c, m: layers(c))

    calls = []
    with pytest.raises(ValueError, match="different structure"):
        run_sweep(
            config_fn(make, ShapeConfig()),
            {"sizes": [(4,), (4, 4)]},
            2,
            chunk_size=2,
            on_chunk=lambda c, out: calls.append(c),
        )
    assert calls == []
    same = run_sweep(config_fn(make, ShapeConfig()), {"sizes": [(4,), (8,)]}, 2, chunk_size=2)
    assert list(same.coords["sizes"]) == [(4,), (8,)] and same.select(sizes=[8])["w0"].shape == (
        2,
        2,
    )
