"""MJX trainer sections (experiments.bench.mjx_ppo): which (seed, impl) pairs a run resumes
with, and which rows the summary takes as cold / warm compile cache. No trainer runs."""

import json
from pathlib import Path

import pytest

from experiments.bench import mjx_brax as bmp
from experiments.bench import mjx_ppo as mp

H100 = Path(__file__).resolve().parents[1] / "benchmarks" / "nvidia-h100-80gb-hbm3"
PAIRS = [(seed, impl) for seed in range(3) for impl in ("jaxrl", "brax")]
STEPS = {"jaxrl": 960, "brax": 1000}


def _row(impl, seed, env_steps=None, **extra):
    return dict(algo="sac", env="hopper", impl=impl, seed=seed,
                env_steps=STEPS[impl] if env_steps is None else env_steps, **extra)  # fmt: skip


def _previous(rows, complete=False, quick=False):
    return {"section": "mjx_sac", "quick": quick, "complete": complete, "rows": rows}


def _resume(previous):
    return mp._resume(previous, False, "sac", "hopper", STEPS, PAIRS)


def test_resume_keeps_matching_rows_and_runs_the_missing_pairs():
    rows = [_row("jaxrl", 0), _row("brax", 0), _row("jaxrl", 1)]
    kept, todo = _resume(_previous(rows))
    assert kept == rows
    assert todo == [(1, "brax"), (2, "jaxrl"), (2, "brax")]


def test_resume_keeps_rows_in_pair_order_and_drops_unwanted_ones():
    rows = [_row("brax", 1), _row("jaxrl", 0), _row("jaxrl", 0, note="again"), _row("jaxrl", 5)]
    kept, todo = _resume(_previous(rows))
    assert kept == rows[1:2] + rows[:1]  # (0, jaxrl) once, seed 5 not wanted
    assert todo == [(0, "brax"), (1, "jaxrl"), (2, "jaxrl"), (2, "brax")]


@pytest.mark.parametrize(
    "previous",
    [
        None,  # no file, or unreadable
        [1, 2],  # not a section's JSON
        {"quick": False, "complete": False},  # no rows
        _previous([_row("jaxrl", 0)], complete=True),  # finished: run again from scratch
        _previous([_row("jaxrl", 0)], complete=None),
        {"quick": False, "rows": [_row("jaxrl", 0)]},  # no complete flag = complete
        _previous([_row("jaxrl", 0)], quick=True),  # the other sizes
        _previous([_row("jaxrl", 0), _row("brax", 0, env_steps=960)]),  # other budget
        _previous([_row("jaxrl", 0), {**_row("brax", 0), "env": "ant"}]),
        _previous([_row("jaxrl", 0), {**_row("brax", 0), "algo": "ppo"}]),
        _previous([_row("jaxrl", 0), {**_row("brax", 0), "impl": "rejax"}]),
        _previous([_row("jaxrl", 0), "row"]),
    ],
)
def test_resume_starts_afresh_from_anything_else(previous):
    assert _resume(previous) == ([], PAIRS)


def test_committed_h100_rows_resume_with_the_seeds_they_lack():
    """The committed H100 JSON (seeds 0-1 of Ant, seed 0 of Humanoid, cut at their caps) has
    the env steps a full-size run plans, so the next GPU call runs only the missing seeds."""
    for env, done in (("ant", 2), ("humanoid", 1)):
        previous = json.loads((H100 / f"mjx_ppo_{env}.json").read_text())
        settings = mp._ppo_settings(env, mp.PPO_STEPS[env], False)
        steps = bmp.env_steps(settings, mp.EPOCHS)
        kept, todo = mp._resume(previous, False, "ppo", env, steps, PAIRS)
        assert kept == previous["rows"]
        assert todo == PAIRS[2 * done :]


def test_env_steps_of_both_libraries():
    """PPO: ``k`` updates per epoch for both; SAC: brax counts its prefill, jaxrl runs
    ``total // num_envs`` vectorised steps in whole epochs."""
    # PPO quick: batch 8 x unroll 5 x 2 minibatches = 80 steps per update, k = ceil(160 / 240)
    ppo = mp._ppo_settings("hopper", 160, True)
    assert bmp.env_steps(ppo, 3) == {"jaxrl": 240, "brax": 240}
    # SAC quick: prefill 64 (8 x 8), k = ceil(448 / 24) = 19 -> brax 64 + 19 * 24 = 520;
    # jaxrl 520 // 8 = 65 updates -> 21 per epoch -> 21 * 3 * 8 = 504.
    sac = mp.dataclasses.replace(mp.sac_settings("hopper"), **mp.QUICK_SAC)
    assert bmp.env_steps(sac, 3) == {"jaxrl": 504, "brax": 520}


def _timed(impl, seed, first_epoch, **extra):
    return dict(algo="ppo", env="ant", impl=impl, seed=seed, env_steps=100, compile_s=seed,
                time_to_first_epoch_s=first_epoch, train_wall_s=10.0 + seed,
                steady_env_steps_per_s=1000.0 + seed, eval_return=float(seed), **extra)  # fmt: skip


def test_summary_cold_and_warm_by_position_without_the_field():
    rows = [_timed("jaxrl", 0, 5.0), _timed("jaxrl", 1, 2.0), _timed("jaxrl", 2, 1.0)]
    s = mp._summary(rows)["ppo/ant/jaxrl"]
    assert (s["compile_s_cold"], s["time_to_first_epoch_s_cold"]) == (0, 5.0)
    assert s["time_to_first_epoch_s_warm"] == 2.0
    assert s["train_wall_s_cold"] == 10.0 and s["seeds"] == 3
    assert s["eval_return_per_seed"] == [0.0, 1.0, 2.0] and s["steady_env_steps_per_s"] == 1001
    one = mp._summary(rows[:1])["ppo/ant/jaxrl"]
    assert one["time_to_first_epoch_s_warm"] is None


def test_summary_cold_and_warm_by_the_field_after_a_resume():
    # seed 0 from an older process (no field), seeds 1-2 from a resumed one: seed 1 is cold
    # again, seed 2 the first warm row.
    rows = [
        _timed("jaxrl", 0, 5.0),
        _timed("brax", 0, 9.0),
        _timed("jaxrl", 1, 6.0, compile_cache="cold"),
        _timed("brax", 1, 8.0, compile_cache="cold"),
        _timed("jaxrl", 2, 1.5, compile_cache="warm"),
    ]
    s = mp._summary(rows)
    assert s["ppo/ant/jaxrl"]["time_to_first_epoch_s_cold"] == 5.0
    assert s["ppo/ant/jaxrl"]["time_to_first_epoch_s_warm"] == 1.5
    assert s["ppo/ant/brax"]["time_to_first_epoch_s_warm"] is None  # seed 1 was cold
    # all rows of a resumed process: the first cold row, the first warm row
    new = [
        _timed("jaxrl", 1, 4.0, compile_cache="warm"),
        _timed("jaxrl", 2, 6.0, compile_cache="cold"),
    ]
    s = mp._summary(new)["ppo/ant/jaxrl"]
    assert (s["compile_s_cold"], s["time_to_first_epoch_s_warm"]) == (2, 4.0)


@pytest.mark.parametrize("env", ["ant", "humanoid"])
def test_summary_of_the_committed_rows_is_the_committed_summary(env):
    """Rows written before the ``compile_cache`` field summarise as they did when written."""
    js = json.loads((H100 / f"mjx_ppo_{env}.json").read_text())
    assert mp._summary(js["rows"]) == js["summary"]
