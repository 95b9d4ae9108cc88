"""experiments/bench/make_tables.py: markers, pending tables, device captions, targets, --check,
loud failures; and the committed benchmark JSON the tables rest on (provenance)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from experiments.bench import make_tables as mt
from experiments.bench.common import target

ROOT = Path(__file__).resolve().parents[1]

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
        "command": "python -m experiments.bench.vs_rejax_ppo --out benchmarks/nvidia-h100",
        "report_command": "python -m experiments.bench.gpu_report --only rejax_ppo",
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
    # the device, the command (and the report's that launched it), the JSON path are named
    assert "**NVIDIA H100**, jax 0.11.2, 2026-12-15." in text
    assert ("Command: `python -m experiments.bench.vs_rejax_ppo --out benchmarks/nvidia-h100`, "
            "launched by `python -m experiments.bench.gpu_report --only rejax_ppo`") in text  # fmt: skip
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
    assert "| rejax_ppo | incomplete (stopped before its end) |" in mt.render_status(data, bench)
    # a run without its peer library says so in its note instead
    noted = {**partial, "note": "rejax missing: jaxrl only"}
    assert "*Incomplete:" not in mt.caption(noted, "rejax_ppo")


def test_check_mode_reports_stale_files_without_writing(tree):
    bench, docs = tree
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs), "--check"]) == 1
    assert (docs / "bench.md").read_text() == DOC
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs)]) == 0
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs), "--check"]) == 0


@pytest.mark.parametrize(
    "x, expected",
    [(None, "-"), (float("nan"), "-"), (1234567, "1,234,567"), (0.123456, "0.123"),
     (12.345, "12.3"), (4.27e9, "4.27e+09"), (512.4, "512"), (True, "yes")],
)  # fmt: skip
def test_fmt(x, expected):
    assert mt.fmt(x) == expected


def test_every_section_has_a_renderer():
    assert set(mt.EXPECTED_TARGETS) <= set(mt.RENDERERS)


def test_dp_renderer_is_the_dp_modules_own_and_its_absence_is_an_error(monkeypatch):
    fake = type("M", (), {"render_dp_solvers": staticmethod(lambda js: f"DP {len(js['rows'])}")})
    monkeypatch.setattr(mt.importlib, "import_module", lambda name: fake)
    assert mt.render_dp_solvers({"rows": [1, 2]}) == "DP 2"

    def missing(name):
        raise ImportError(name)

    monkeypatch.setattr(mt.importlib, "import_module", missing)
    with pytest.raises(mt.TableError, match="experiments.bench.dp_solvers.render_dp_solvers"):
        mt.render_dp_solvers({"rows": [{"x": 1}]})


def test_two_folders_of_one_device_get_their_folder_in_the_heading():
    data = {
        "gpu-a": {"tabular": {"device": "NVIDIA H200"}},
        "nvidia-h200": {"rejax_ppo": {"device": "NVIDIA H200"}},
        "nvidia-h100": {"rejax_ppo": {"device": "NVIDIA H100"}},
        "cpu": {"pqn": {}},
    }
    assert mt.device_names(data, ["gpu-a", "nvidia-h100", "nvidia-h200", "cpu"]) == [
        "NVIDIA H200 (benchmarks/gpu-a)",
        "NVIDIA H100",
        "NVIDIA H200 (benchmarks/nvidia-h200)",
        "cpu",
    ]


@pytest.mark.parametrize(
    ("js", "cell"),
    [
        ({"elapsed_s": 80.04}, "measured in 80.0 s"),
        ({"elapsed_s": 80.04, "calls": 1}, "measured in 80.0 s"),
        ({"elapsed_s": 155.4, "calls": 3}, "measured over 3 runs (the last 155 s)"),
        ({"elapsed_s": None, "calls": 2}, "measured over 2 runs"),
        ({}, "measured"),
    ],
)
def test_a_resumed_section_names_its_runs_not_the_last_ones_time(js, cell):
    """``elapsed_s`` of a section resumed over several runs is the last run's time only."""
    assert mt.measured_cell(js) == cell


# ----------------------------------------------------------------------------- loud failures


@pytest.mark.parametrize(
    ("break_it", "message"),
    [
        # a JSON without the fields its renderer reads
        (lambda b, d: (b / "nvidia-h100" / "rejax_ppo.json").write_text('{"device": "X"}'),
         r"table rejax_ppo: cannot render benchmarks/nvidia-h100/rejax_ppo.json: KeyError"),
        (lambda b, d: (b / "nvidia-h100" / "mjx_env.json").write_text("{not json"),
         r"mjx_env.json: not valid JSON"),
        (lambda b, d: (d / "bench.md").write_text("<!-- table:rejax_ppp -->\n<!-- /table -->\n"),
         r"bench.md: unknown table 'rejax_ppp'"),
    ],
)  # fmt: skip
def test_a_missing_or_broken_input_stops_the_run_and_writes_nothing(tree, capsys, break_it,
                                                                     message):  # fmt: skip
    bench, docs = tree
    (docs / "other.md").write_text(DOC)  # a second page, fine on its own: not written either
    break_it(bench, docs)
    before = {p: p.read_text() for p in docs.glob("*.md")}
    assert mt.main(["--bench-dir", str(bench), "--docs", str(docs)]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert {p: p.read_text() for p in docs.glob("*.md")} == before


def test_a_missing_benchmark_folder_is_an_error(tmp_path, capsys):
    (tmp_path / "docs").mkdir()
    args = ["--bench-dir", str(tmp_path / "nope"), "--docs", str(tmp_path / "docs")]
    assert mt.main(args) == 2
    assert "no benchmark folder" in capsys.readouterr().err


# ----------------------------------------------------------------------------- claims


def test_a_target_on_less_evidence_than_it_asks_is_inconclusive_in_its_row():
    ant = target("return", ">= brax", 216.1, True, peer=210.4, seeds=3, seeds_asked=3,
                 budget=5_898_240, budget_asked=50_000_000)  # fmt: skip
    assert (ant["status"], ant["observed"]) == ("inconclusive", "met")
    assert mt.target_cell(ant) == "inconclusive, n=3 at 12% of the budget (216)"
    one = target("return", ">= brax", 434.0, False, seeds=1, seeds_asked=3,
                 budget=3_932_160, budget_asked=50_000_000)  # fmt: skip
    assert mt.target_cell(one) == "inconclusive, n=1 of 3 asked at 8% of the budget (434)"
    full = target("return", ">= brax", 500.0, True, seeds=5, seeds_asked=5, budget=50_000_000,
                  budget_asked=50_000_000)  # fmt: skip
    assert mt.target_cell(full) == "met (500)"
    assert mt.target_cell(target("x", ">= 1x", None, None, seeds=1, seeds_asked=3)) == "pending"


def test_a_json_without_its_command_says_so_in_the_caption():
    js = {"device": "NVIDIA H200", "jax_version": "0.11.2", "command": None,
          "command_note": "not recorded", "_path": "benchmarks/nvidia-h200/bench_tabular.json"}  # fmt: skip
    text = mt.caption(js, "tabular")
    assert text.startswith("**NVIDIA H200**, jax 0.11.2. Command: not recorded")
    assert "`None`" not in text


# ----------------------------------------------------------------------------- committed JSON

BENCH = ROOT / "benchmarks"
COMMITTED = sorted(BENCH.glob("*/*.json"))
ABSOLUTE = re.compile(r"(?:^|[\s\"'=(:])/(?:tmp|root|home|work|opt|usr|mnt|scratch|var|Users)/")
TEMPLATE = re.compile(r"^python -m experiments\.bench\.gpu_report --only \w+( --quick)?$")


def _strings(x):
    if isinstance(x, dict):
        for k, v in x.items():
            yield k
            yield from _strings(v)
    elif isinstance(x, list):
        for v in x:
            yield from _strings(v)
    elif isinstance(x, str):
        yield x


def test_committed_benchmark_files_are_json_and_figures_only():
    assert COMMITTED, "no committed benchmark JSON"
    others = [p for p in BENCH.glob("*/*") if p.suffix not in (".json", ".png")]
    assert others == [], f"raw logs or other files in benchmarks/: {others}"


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_committed_json_names_no_folder_of_the_producing_machine(path):
    bad = [s for s in _strings(json.loads(path.read_text())) if ABSOLUTE.search(s)]
    assert bad == []


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_committed_json_records_its_command_or_says_it_was_not_recorded(path):
    js = json.loads(path.read_text())
    if path.name == "report.json":  # a list of the report's runs
        return
    command = js.get("command", "missing")
    if command is None:
        assert js.get("command_note"), "a command that was not recorded says so (command_note)"
    else:
        assert isinstance(command, str) and command.startswith("python ")
        assert not TEMPLATE.match(command), "a template, not the command that ran"
    if "section" in js and not path.name.endswith(".error.json"):  # written by a section
        assert isinstance(js["jax"], str) and re.match(r"\d+\.\d+", js["jax"])
        assert js["device"] and js["date"]


def test_one_folder_per_device_named_by_the_harness_slug():
    from experiments.bench.common import slugify

    devices = {}
    for path in COMMITTED:
        device = json.loads(path.read_text()).get("device")
        if isinstance(device, str) and not device.startswith("cpu"):  # CPUs: benchmarks/cpu
            devices.setdefault(device, set()).add(path.parent.name)
    assert devices, "no device named in the committed JSON"
    for device, folders in devices.items():
        assert folders == {slugify(device)}, (device, folders)


def test_the_docs_tables_are_generated_from_the_committed_json():
    """No hand edit of a generated table: regenerating the docs changes nothing."""
    assert mt.regenerate(BENCH, ROOT / "docs", check=True) == []
