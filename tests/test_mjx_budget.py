"""experiments.bench.mjx_budget: the full-budget MJX PPO sections' statistics (IQM,
bootstrap intervals, probability of improvement), targets, unit planning against the
deadline, and the generated tables and curves. No trainer runs."""

import json

import numpy as np
import pytest
import scipy.stats

from experiments.bench import mjx_budget as mb
from experiments.bench.common import DEADLINE_ENV, SectionArgs


@pytest.mark.parametrize("n", [1, 3, 4, 5, 8, 13])
def test_iqm_is_scipys_quarter_trimmed_mean(n):
    x = np.random.default_rng(n).normal(size=n) * 100
    assert mb.iqm(x) == pytest.approx(scipy.stats.trim_mean(x, 0.25))


def test_probability_of_improvement_by_hand():
    # 6 pairs: 3 > 1, 3 > 2, 2 > 1; ties 2 = 2 and 1 = 1 (one half each); 1 < 2
    assert mb.prob_improvement([3.0, 2.0, 1.0], [1.0, 2.0]) == pytest.approx(4 / 6)
    assert mb.prob_improvement([5.0], [1.0, 2.0]) == 1.0


def _jaxrl_row(greedy, train, seeds=None):
    n = len(greedy)
    point = {"env_steps": 10, "wall_s": 5.0, "greedy_return": greedy, "episode_length": [9.0] * n}
    return {"impl": "jaxrl", "seed": None, "seeds": seeds or list(range(n)), "env_steps": 100,
            "compile_s": 2.0, "steady_env_steps_per_s": 50.0, "train_wall_s": 20.0,
            "curve": [{**point, "env_steps": 0}, point], "eval_return": greedy,
            "eval_episode_length": [9.0] * n, "train_return": train,
            "stochastic_return": [g / 2 for g in greedy],
            "noise_scaled": {"0.0": {"return": greedy, "episode_length": [9.0] * n}}}  # fmt: skip


def _brax_row(seed, greedy, wall=30.0):
    point = {"env_steps": 10, "wall_s": 5.0, "greedy_return": [greedy], "episode_length": [9.0]}
    return {"impl": "brax", "seed": seed, "env_steps": 100, "compile_s": 1.0,
            "steady_env_steps_per_s": 40.0, "train_wall_s": wall,
            "curve": [{**point, "env_steps": 0}, point], "eval_return": [greedy],
            "eval_episode_length": [9.0], "stochastic_return": [greedy]}  # fmt: skip


def test_summary_intervals_contain_the_estimates_and_targets_follow_the_evidence():
    rows = [_jaxrl_row([10.0, 12.0, 11.0, 30.0, 9.0], [8.0, 9.0, 10.0, 12.0, 40.0])]
    rows += [_brax_row(s, g) for s, g in enumerate([8.0, 9.0, 10.0])]
    s = mb.summarize(rows)
    ours, theirs = s["jaxrl"], s["brax"]
    assert ours["greedy_iqm"] == pytest.approx(11.0)  # middle three of five
    assert ours["greedy_iqm_ci"][0] <= ours["greedy_iqm"] <= ours["greedy_iqm_ci"][1]
    assert ours["greedy_mean_ci"][0] <= ours["greedy_mean"] <= ours["greedy_mean_ci"][1]
    assert theirs["wall_s_all_seeds"] == 90.0 and ours["wall_s_all_seeds"] == 20.0
    assert s["p_jaxrl_beats_brax"] == pytest.approx(mb.prob_improvement(
        ours["greedy_per_seed"], theirs["greedy_per_seed"]))  # fmt: skip
    assert mb.summarize(rows) == s  # the bootstrap has a fixed seed
    t = mb.targets(s, 5, 50_000_000)
    # 3 of 5 brax seeds at 100 of 50M steps: the return target is inconclusive, not met
    assert (t["return_iqm"]["status"], t["return_iqm"]["observed"]) == ("inconclusive", "met")
    assert "wall_all_seeds" not in t  # needs all of brax's seeds
    rows += [_brax_row(3, 8.0), _brax_row(4, 8.0)]
    wall = mb.targets(mb.summarize(rows), 5, 50_000_000)["wall_all_seeds"]
    assert wall["value"] == pytest.approx(20.0 / 150.0) and wall["status"] == "met"
    # seed 4: greedy 9 below half its training return 40
    assert mb.brittle_seeds(rows) == [{"seed": 4, "greedy_return": 9.0, "train_return": 40.0}]


def test_units_that_do_not_fit_the_deadline_are_not_started(monkeypatch, tmp_path):
    ran = []
    monkeypatch.setattr(mb, "have", lambda name: True)
    monkeypatch.setattr(mb.bmp, "patch_jax_for_brax", lambda: None)
    monkeypatch.setattr(mb, "run_jaxrl", lambda plan: ran.append("jaxrl") or _jaxrl_row(
        [1.0] * plan.seeds, [1.0] * plan.seeds))  # fmt: skip
    monkeypatch.setattr(mb, "run_brax", lambda plan, seed, matched: ran.append((seed, matched))
                        or _brax_row(seed, 1.0))  # fmt: skip
    monkeypatch.setattr(mb, "run_jaxrl_1seed", lambda plan: ran.append("1seed") or {
        "impl": "jaxrl_1seed", "seed": 0, "env_steps": 100, "compile_s": 1.0,
        "epoch_s": [1.0], "steady_env_steps_per_s": 60.0})  # fmt: skip
    expected = mb.EXPECTED_S["ant"]
    # room for the one-seed run only: the longer units are passed over, not run
    assert expected["jaxrl_1seed"] < 100 < min(expected["jaxrl"], expected["brax"])
    monkeypatch.setenv(DEADLINE_ENV, str(mb.time.time() + 100))
    out = mb.run_section(SectionArgs(out=tmp_path, quick=False), "mjx_ppo_ant", "ant")
    assert ran == ["1seed"] and out["complete"] is False
    written = json.loads((tmp_path / "mjx_ppo_ant.json").read_text())
    assert [r["impl"] for r in written["rows"]] == ["jaxrl_1seed"]
    # the next call keeps that row and runs the others
    monkeypatch.delenv(DEADLINE_ENV)
    ran.clear()
    out = mb.run_section(SectionArgs(out=tmp_path, quick=False), "mjx_ppo_ant", "ant")
    brax = [(s, False) for s in range(mb.SEEDS)] + [(s, True) for s in range(mb.MATCHED_SEEDS)]
    assert ran == ["jaxrl", *brax]
    assert out["complete"] is True and out["calls"] == 2


def test_render_and_curves_of_a_section(tmp_path):
    rows = [_jaxrl_row([10.0, 12.0], [8.0, 30.0]), _brax_row(0, 9.0), _brax_row(1, 7.0)]
    js = {"env": "ant", "device": "Fake GPU", "rows": rows, "summary": mb.summarize(rows),
          "brittle_seeds": mb.brittle_seeds(rows)}  # fmt: skip
    text = mb.render(js)
    assert "| jaxrl (5 seeds, one program) | 2 | 11 [10, 12]" in text
    assert "P(a jaxrl seed's greedy return > a brax seed's) = 1.00" in text
    assert "seed 1 (12 greedy, 30 training)" in text
    mb.plot_curves(js, tmp_path / "curves.png")
    assert (tmp_path / "curves.png").read_bytes()[:4] == b"\x89PNG"
    expect = mb.render_expectation({"mjx_ppo_ant": js})
    assert "| ant | Fake GPU | 2 | 100 | 11 [10, 12] | 10 - 12 | 20 s (2 s compiling) |" in expect


def test_env_batch_section_records_out_of_memory_and_names_the_saturation_point(
    monkeypatch, tmp_path
):
    from experiments.bench import mjx_env_batch as eb

    speed = {2: 100.0, 4: 190.0, 8: 200.0}  # steps/s by batch; 16 does not fit

    def bench(env, n, calls, repeats, wrapped):
        if n > 8:
            raise RuntimeError("RESOURCE_EXHAUSTED: Out of memory while trying to allocate")
        return {"reset_compile_s": 1.0, "step_compile_s": 1.0, "step_s": n / speed[n]}

    monkeypatch.setattr(eb, "have", lambda name: False)  # jaxrl only
    monkeypatch.setattr(eb.mjx_env, "bench_ours", bench)
    monkeypatch.setitem(eb.QUICK, "batches", (2, 4, 8, 16, 32))
    out = eb.run(SectionArgs(out=tmp_path, quick=True))
    raw = [r for r in out["rows"] if not r["wrapped"]]
    assert [r["num_envs"] for r in raw] == [2, 4, 8, 16]  # 32 not tried after 16 failed
    assert raw[-1]["out_of_memory"] and raw[1]["env_steps_per_s"] == pytest.approx(190.0)
    (s,) = [x for x in out["summary"] if not x["wrapped"]]
    assert (s["peak_num_envs"], s["saturation_num_envs"]) == (8, 4)  # 190 >= 0.9 * 200
    assert out["complete"] is False  # no brax: the peer's rows are missing
