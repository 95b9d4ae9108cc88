"""Resuming an unfinished section (experiments.bench.common.resume): which (seed, impl)
pairs the MJX trainer sections (experiments.bench.mjx_ppo) and which (seeds, lib, variant)
rows the rejax sections (experiments.bench.vs_rejax) run again, which rows the MJX summary
takes as cold / warm compile cache and what its targets claim; and what every section's JSON
records of where it comes from (experiments.bench.common.section_main). No trainer runs."""

import json
import sys
import textwrap
from pathlib import Path

import pytest

from experiments.bench import mjx_brax as bmp
from experiments.bench import mjx_ppo as mp
from experiments.bench import vs_rejax as vr
from experiments.bench.common import REPORT_COMMAND_ENV, calls_so_far
from tests.in_process import run_as_main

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


def _unfinished(previous: dict, keep: int) -> dict:
    """A committed JSON as a call cut at its cap after its first ``keep`` rows left it."""
    return {**previous, "rows": previous["rows"][:keep], "complete": False}


def test_committed_h100_rows_resume_with_the_units_they_lack():
    """The committed H100 JSONs of the full-budget PPO sections are unfinished files of the
    sizes a full run plans: cut after any row, the next GPU call runs only the units after
    it (experiments.bench.mjx_budget)."""
    from experiments.bench import mjx_budget as mb
    from experiments.bench.common import resume

    for env in ("ant", "humanoid"):
        committed = json.loads((H100 / f"mjx_ppo_{env}.json").read_text())
        plan = mb.make_plan(f"mjx_ppo_{env}", env, quick=False)
        units = plan.units(with_brax=True)
        assert committed["complete"] is False and committed["env_steps_per_seed"] == plan.env_steps
        done = [(r["impl"], r["seed"]) for r in committed["rows"]]
        assert set(done) <= set(units) and len(set(done)) == len(done)
        for keep in range(1, len(done) + 1):
            previous = _unfinished(committed, keep)
            kept, todo = resume(previous, False, mb._matches(plan),
                                lambda r: (r.get("impl"), r.get("seed")), units)  # fmt: skip
            assert sorted(map(str, kept)) == sorted(map(str, previous["rows"]))
            assert todo == [u for u in units if u not in done[:keep]]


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
    """The statistics and targets in the committed JSON follow from its rows by the rules of
    experiments.bench.mjx_budget (bootstrap with its fixed seed: the same intervals)."""
    from experiments.bench import mjx_budget as mb

    js = json.loads((H100 / f"mjx_ppo_{env}.json").read_text())
    summary = json.loads(json.dumps(mb.summarize(js["rows"])))  # tuples as JSON lists
    assert summary == js["summary"]
    assert mb.targets(js["summary"], js["seeds_planned"], 50_000_000) == js["targets"]


def test_targets_compare_warm_with_warm_and_settle_no_return_below_the_asked_evidence():
    rows = [_timed("jaxrl", 0, 40.0), _timed("brax", 0, 70.0),
            _timed("jaxrl", 1, 10.0), _timed("brax", 1, 40.0)]  # fmt: skip
    t = mp._targets(mp._summary(rows), "ppo", "ant")
    assert t["ppo_ant_first_epoch"]["value"] == pytest.approx(40 / 70)  # both cold
    assert t["ppo_ant_first_epoch_cached"]["value"] == pytest.approx(10 / 40)  # both warm
    ret = t["ppo_ant_return"]  # 2 seeds of 100 steps: short of 3 seeds at brax's 50M
    assert (ret["status"], ret["observed"], ret["seeds"], ret["seeds_asked"]) == (
        "inconclusive",
        "met",
        2,
        mp.SEEDS,
    )
    assert ret["budget_asked"] == mp.published_budget("ppo", "ant") == 50_000_000
    # brax without a warm row: the warm comparison is pending, not jaxrl warm vs brax cold
    t = mp._targets(mp._summary(rows[:3]), "ppo", "ant")
    assert t["ppo_ant_first_epoch_cached"]["status"] == "pending"


# rejax sections (experiments.bench.vs_rejax): (seeds, lib, variant) rows kept / left to run.

LIBS = ("jaxrl", "rejax")
DQN = vr.sizes("dqn", False)
DQN_PLAN, _ = vr.plan("dqn", vr.SEEDS, LIBS, vr.VARIANT_SEEDS)


def _rejax_row(n, lib, variant="default", **extra):
    row = dict(seeds=n, lib=lib, algo="dqn", variant=variant, steps_per_seed=100_000, run_s=1.0)
    return {**row, **extra}


def _rejax_previous(rows, complete=False, quick=False, **header):
    kernels = {"jaxrl": {"per_train_iteration": 7}, "rejax": {"per_train_iteration": 9}}
    return {**DQN, "quick": quick, "complete": complete, "rows": rows, "kernels": kernels,
            **header}  # fmt: skip


def _rejax_resume(previous):
    return vr.resume_compare(previous, False, DQN, DQN_PLAN)


def test_rejax_plan_default_rows_then_the_ppo_variants():
    planned, variants = vr.plan("ppo", (1, 16), LIBS, 256)
    assert planned[:4] == [(1, "jaxrl", "default"), (1, "rejax", "default"),
                           (16, "jaxrl", "default"), (16, "rejax", "default")]  # fmt: skip
    assert variants["default"] == {}
    assert planned[4:] == [(256, "jaxrl", v) for v in variants if v != "default"]
    assert vr.plan("dqn", (2,), ("jaxrl",), 2) == ([(2, "jaxrl", "default")], {"default": {}})


def test_rejax_resume_keeps_matching_rows_and_their_kernels():
    rows = [_rejax_row(1, "jaxrl"), _rejax_row(1, "rejax"), _rejax_row(16, "jaxrl"),
            _rejax_row(16, "jaxrl", note="again"), _rejax_row(4096, "jaxrl")]  # fmt: skip
    kept, todo, kernels = _rejax_resume(_rejax_previous(rows))
    assert kept == rows[:3]  # (16, jaxrl) once, 4,096 seeds not planned
    assert todo == [(16, "rejax", "default")] + [
        (n, lib, "default") for n in (256, 1024) for lib in LIBS
    ]
    assert kernels == {"jaxrl": {"per_train_iteration": 7}, "rejax": {"per_train_iteration": 9}}


def test_rejax_resume_measures_kernels_again_with_the_first_seed_count():
    """A lib's kernel counts come with its row at the first seed count: kept with that row,
    measured again when the row runs again."""
    rows = [_rejax_row(1, "jaxrl"), _rejax_row(16, "jaxrl"), _rejax_row(16, "rejax")]
    kept, todo, kernels = _rejax_resume(_rejax_previous(rows))
    assert todo[0] == (1, "rejax", "default") and list(kernels) == ["jaxrl"]
    kept, todo, kernels = _rejax_resume({**_rejax_previous(rows), "kernels": "?"})
    assert len(kept) == 3 and kernels == {}


@pytest.mark.parametrize(
    "previous",
    [
        None,
        [1, 2],
        {**DQN, "quick": False, "complete": False},  # no rows
        _rejax_previous([_rejax_row(1, "jaxrl")], complete=True),  # finished
        {**_rejax_previous([_rejax_row(1, "jaxrl")]), "complete": None},
        _rejax_previous([_rejax_row(1, "jaxrl")], quick=True),
        _rejax_previous([_rejax_row(1, "jaxrl")], eval_episodes=4),
        _rejax_previous([_rejax_row(1, "jaxrl")], steps_per_seed=1_200),
        _rejax_previous([_rejax_row(1, "jaxrl")], algo="ppo"),
        _rejax_previous([_rejax_row(1, "jaxrl")], env="Acrobot-v1"),
        _rejax_previous([_rejax_row(1, "jaxrl"), _rejax_row(1, "rejax", steps_per_seed=1_200)]),
        _rejax_previous([_rejax_row(1, "jaxrl"), _rejax_row(1, "rejax", algo="ppo")]),
        _rejax_previous([_rejax_row(1, "jaxrl"), _rejax_row(256, "jaxrl", "clip=True")]),
        _rejax_previous([_rejax_row(1, "jaxrl"), "row"]),
    ],
)
def test_rejax_resume_starts_afresh_from_anything_else(previous):
    assert _rejax_resume(previous) == ([], DQN_PLAN, {})


def test_rejax_resume_keeps_ppo_variant_rows_by_the_same_rule():
    ppo = vr.sizes("ppo", True)
    planned, variants = vr.plan("ppo", (2,), LIBS, 2)
    rows = [_rejax_row(n, lib, v, algo="ppo", steps_per_seed=ppo["steps_per_seed"])
            for n, lib, v in planned[::-1]]  # fmt: skip
    previous = {**_rejax_previous(rows, quick=True), **ppo}
    kept, todo, _ = vr.resume_compare(previous, True, ppo, planned)
    assert kept == rows[::-1] and todo == []


def test_committed_h100_rejax_dqn_resumes_with_rejax_at_1024_seeds():
    """The committed H100 DQN JSON (finished over two calls: the first was cut at its cap
    after jaxrl's 1,024 seeds) has the sizes of a full-size run: cut there again, the next
    GPU call would run only rejax at 1,024 seeds, with the kernel counts kept."""
    committed = json.loads((H100 / "rejax_dqn.json").read_text())
    assert committed["complete"] is True and committed["calls"] == 2
    previous = _unfinished(committed, 7)
    kept, todo, kernels = _rejax_resume(previous)
    assert kept == previous["rows"]
    assert todo == [(1024, "rejax", "default")]
    assert kernels == previous["kernels"] and set(kernels) == set(LIBS)
    assert _rejax_resume(committed) == ([], DQN_PLAN, {})


@pytest.mark.parametrize(
    ("previous", "resumed", "calls"),
    [
        (None, False, 1),
        ({"calls": 3}, False, 1),  # not resumed: its rows are not kept
        ({"rows": []}, True, 2),  # written before calls were counted: one call
        ({"calls": 2}, True, 3),
        ({"calls": "2"}, True, 2),
        ({"calls": 0}, True, 2),
    ],
)
def test_calls_so_far_counts_the_calls_whose_rows_a_file_holds(previous, resumed, calls):
    assert calls_so_far(previous, resumed) == calls


# What a section's JSON records (experiments.bench.common.section_main / meta).

FAKE_SECTION = """
from experiments.bench.common import section_main

if __name__ == "__main__":
    section_main("fake", lambda args: {"rows": [1], **RESULT})
"""


def _run_fake(tmp_path, monkeypatch, result, env=None):
    pkg = tmp_path / "fakebench"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "fake.py").write_text(f"RESULT = {result!r}\n" + textwrap.dedent(FAKE_SECTION))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    for name in ("fakebench", "fakebench.fake"):  # another test's copy, from its own folder
        monkeypatch.delitem(sys.modules, name, raising=False)
    run_as_main("fakebench.fake", ["--out", str(tmp_path / "out" / "dev"), "--quick"], env)
    return json.loads((tmp_path / "out" / "dev" / "fake.json").read_text())


def test_a_section_records_the_command_that_ran_and_the_report_that_launched_it(
    tmp_path, monkeypatch
):
    report = "python -m experiments.bench.gpu_report --only fake --quick"
    js = _run_fake(tmp_path, monkeypatch, {}, {REPORT_COMMAND_ENV: report})
    # from sys.argv; the output folder relative to the working directory, not absolute
    assert js["command"] == "python -m fakebench.fake --out out/dev --quick"
    assert js["report_command"] == report
    assert isinstance(js["jax"], str) and js["device"] and js["date"] and js["rows"] == [1]
    monkeypatch.delenv(REPORT_COMMAND_ENV, raising=False)
    assert _run_fake(tmp_path, monkeypatch, {})["report_command"] is None  # run alone


@pytest.mark.parametrize("key", ["jax", "device", "command"])
def test_a_section_cannot_hide_its_provenance_under_its_own_keys(tmp_path, monkeypatch, key):
    with pytest.raises(ValueError, match=f"must not set \\['{key}'\\]"):
        _run_fake(tmp_path, monkeypatch, {key: {"steps": []}})
