"""Resuming an unfinished section (experiments.bench.common.resume): which units the MJX
sections at brax's budget (experiments.bench.mjx_budget) and which (seeds, lib, variant)
rows the rejax sections (experiments.bench.vs_rejax) run again, what the committed MJX
summaries and targets follow from, how a SAC budget is split; and what every section's JSON
records of where it comes from (experiments.bench.common.section_main). No trainer runs."""

import json
import sys
import textwrap
from pathlib import Path

import pytest

from experiments.bench import vs_rejax as vr
from experiments.bench.common import REPORT_COMMAND_ENV, calls_so_far
from tests.in_process import run_as_main

H100 = Path(__file__).resolve().parents[1] / "benchmarks" / "nvidia-h100-80gb-hbm3"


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


def test_sac_plan_gives_jaxrl_brax_s_budget_split_into_whole_epochs():
    """brax prefills ``min_replay_size`` steps (whole vectorised steps), then runs equal
    epochs; jaxrl's first epoch fills its buffer too: quick sizes, prefill 64 (8 x 8),
    k = ceil(448 / 16) = 28 -> brax 64 + 28 * 2 * 8 = 512; jaxrl 512 // 8 = 64 updates,
    32 per epoch -> 32 * 2 * 8 = 512."""
    from experiments.bench import mjx_budget as mb

    plan = mb.make_plan("mjx_sac", "hopper", quick=True, algo="sac")
    assert (plan.epochs, plan.settings.num_envs) == (2, 8)
    assert plan.brax_env_steps == 512 and plan.env_steps == 512 and plan.k == 32
    assert plan.config().num_updates == plan.k * plan.epochs
    assert ("brax_matched", 0) not in plan.units(with_brax=True)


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
