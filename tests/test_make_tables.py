"""benchmarks/make_tables.py: markers, pending tables, device captions, targets, --check."""

from __future__ import annotations

import json

import pytest

from benchmarks import make_tables as mt

DOC = """# Bench

<!-- table:rejax_ppo -->
stale text
<!-- /table -->

<!-- table:mjx_env -->
<!-- /table -->

<!-- table:tabular@other-gpu -->
<!-- /table -->

<!-- table:targets -->
<!-- /table -->

<!-- table:my_new_section -->
<!-- /table -->
"""


def _rejax_json(device: str, quick: bool = False) -> dict:
    rows = []
    for lib, run_s, ret in (("jaxrl", 2.0, 480.0), ("rejax", 5.0, 440.0)):
        rows.append({"algo": "ppo", "lib": lib, "variant": "default", "seeds": 256,
                     "run_s": run_s, "compile_s": 10.0, "greedy_return_mean": ret,
                     "env_steps_per_s": 1.0})  # fmt: skip
    return {
        "device": device, "jax": "0.11.2", "date": "2026-12-15T08:00:00+00:00", "quick": quick,
        "command": "python -m experiments.bench.gpu_report --only rejax_ppo",
        "rows": rows,
        "targets": {"ppo_speed_256": {"label": "PPO speed", "goal": ">= 1.5x", "value": 2.5,
                                      "status": "met"}},
    }  # fmt: skip


@pytest.fixture
def tree(tmp_path):
    bench, docs = tmp_path / "benchmarks", tmp_path / "docs"
    (bench / "nvidia-h100").mkdir(parents=True)
    docs.mkdir()
    (bench / "nvidia-h100" / "rejax_ppo.json").write_text(json.dumps(_rejax_json("NVIDIA H100")))
    (bench / "nvidia-h100" / "my_new_section.json").write_text(
        json.dumps({"device": "NVIDIA H100", "rows": [{"a": 1, "b": 2.5}, {"a": 2, "b": None}]})
    )
    (bench / "nvidia-h100" / "mjx_env.error.json").write_text("{}")  # never a table
    (docs / "bench.md").write_text(DOC)
    return bench, docs


def test_markers_are_filled_and_rerun_is_a_no_op(tree):
    bench, docs = tree
    assert mt.regenerate(bench, docs) == [docs / "bench.md"]
    text = (docs / "bench.md").read_text()
    assert "stale text" not in text
    # the device, the command and the JSON path are named above the table
    assert "**NVIDIA H100**" in text and "--only rejax_ppo" in text
    assert "benchmarks/nvidia-h100/rejax_ppo.json" in text
    assert "| 256 | 2.00 | 5.00 | 2.50x | 480 | 440 |" in text
    # no JSON (only an error file) -> pending, naming the command to run
    mjx = text.split("<!-- table:mjx_env -->")[1].split("<!-- /table -->")[0]
    assert "Pending" in mjx and "--only mjx_env" in mjx
    # a device folder that does not exist -> pending
    assert "Pending" in text.split("<!-- table:tabular@other-gpu -->")[1].split("<!--")[0]
    # unknown NAME with a JSON: the generic rows renderer
    assert "| a | b |" in text and "| 2 | - |" in text
    # idempotent
    assert mt.regenerate(bench, docs) == []


def test_targets_table_reports_met_missed_pending_and_ignores_quick(tree):
    bench, docs = tree
    (bench / "cpu").mkdir()
    (bench / "cpu" / "rejax_ppo.json").write_text(json.dumps(_rejax_json("cpu", quick=True)))
    text = mt.render_targets(mt.load(bench))
    line = next(x for x in text.splitlines() if "PPO throughput vs rejax, 256 seeds" in x)
    assert "met (2.50)" in line
    assert "cpu" not in text.splitlines()[0]  # quick-only device has no column
    dqn = next(x for x in text.splitlines() if "DQN throughput" in x)
    assert dqn.endswith("| pending |")


def test_an_incomplete_section_is_flagged_in_its_caption_targets_and_status(tree):
    bench, docs = tree
    partial = {**_rejax_json("NVIDIA H100"), "complete": False}
    (bench / "nvidia-h100" / "rejax_ppo.json").write_text(json.dumps(partial))
    data = mt.load(bench)
    js = data["nvidia-h100"]["rejax_ppo"]
    assert "*Incomplete:" in mt.caption(js, "rejax_ppo")
    assert "met (2.50), incomplete run" in mt.render_targets(data)
    assert "| rejax_ppo | 1 | 235 | incomplete (stopped at its cap) |" in mt.render_status(
        data, bench
    )
    # a run without its peer library says so in its note instead
    noted = {**partial, "note": "rejax missing: jaxrl only"}
    assert "*Incomplete:" not in mt.caption(noted, "rejax_ppo")


def test_check_mode_reports_stale_files_without_writing(tree):
    bench, docs = tree
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs), "--check"]) == 1
    assert (docs / "bench.md").read_text() == DOC
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs)]) == 0
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs), "--check"]) == 0


def test_legacy_json_gets_targets_from_its_rows(tmp_path):
    folder = tmp_path / "h200"
    folder.mkdir()
    rows = [{"algo": "ppo", "lib": lib, "seeds": 256, "run_s": t, "compile_s": 1.0,
             "final_return_mean": r} for lib, t, r in (("jaxrl", 3.46, 419.0),
                                                        ("rejax", 3.91, 442.0))]  # fmt: skip
    (folder / "bench_rejax.json").write_text(json.dumps({"device": "NVIDIA H200", "rows": rows}))
    data = mt.load(tmp_path)
    assert "rejax_dqn" not in data["h200"]  # no DQN rows: not a DQN measurement
    t = data["h200"]["rejax_ppo"]["targets"]
    assert t["ppo_speed_256"]["status"] == "missed"
    assert t["ppo_speed_256"]["value"] == pytest.approx(3.91 / 3.46)
    assert t["ppo_return_256"]["status"] == "missed"


@pytest.mark.parametrize(
    "x, expected",
    [(None, "-"), (float("nan"), "-"), (1234567, "1,234,567"), (0.123456, "0.123"),
     (12.345, "12.3"), (4.27e9, "4.27e+09"), (512.4, "512"), (True, "yes")],
)  # fmt: skip
def test_fmt(x, expected):
    assert mt.fmt(x) == expected


def test_every_section_has_a_renderer():
    assert set(mt.EXPECTED_TARGETS) <= set(mt.RENDERERS)


def test_dp_renderer_is_the_dp_modules_own_when_it_has_one(monkeypatch):
    fake = type("M", (), {"render_dp_solvers": staticmethod(lambda js: f"DP {len(js['rows'])}")})
    monkeypatch.setattr(mt.importlib, "import_module", lambda name: fake)
    assert mt.render_dp_solvers({"rows": [1, 2]}) == "DP 2"

    def missing(name):
        raise ImportError(name)

    monkeypatch.setattr(mt.importlib, "import_module", missing)
    assert mt.render_dp_solvers({"rows": [{"x": 1}]}).startswith("| x |")


def test_two_folders_of_one_device_get_their_folder_in_the_heading():
    data = {
        "h200": {"tabular": {"device": "NVIDIA H200"}},
        "nvidia-h200": {"rejax_ppo": {"device": "NVIDIA H200"}},
        "nvidia-h100": {"rejax_ppo": {"device": "NVIDIA H100"}},
        "cpu": {"pqn": {}},
    }
    assert mt.device_names(data, ["h200", "nvidia-h100", "nvidia-h200", "cpu"]) == [
        "NVIDIA H200 (benchmarks/h200)",
        "NVIDIA H100",
        "NVIDIA H200 (benchmarks/nvidia-h200)",
        "cpu",
    ]


@pytest.mark.parametrize(
    ("js", "cell"),
    [
        ({"elapsed_s": 80.04}, "measured in 80.0 s"),
        ({"elapsed_s": 80.04, "calls": 1}, "measured in 80.0 s"),
        ({"elapsed_s": 155.4, "calls": 3}, "measured over 3 calls (the last 155 s)"),
        ({"elapsed_s": None, "calls": 2}, "measured over 2 calls"),
        ({}, "measured"),
    ],
)
def test_a_resumed_section_names_its_calls_not_the_last_ones_time(js, cell):
    """``elapsed_s`` of a section resumed over several calls is the last call's time only."""
    assert mt.measured_cell(js) == cell
