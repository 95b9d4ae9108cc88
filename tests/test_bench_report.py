"""experiments.bench.gpu_report: resumable sections, failures isolated, time budget, and the
whole report in --quick mode on CPU (so a GPU call never fails on a typo)."""

from __future__ import annotations

import json
import shutil
import textwrap
import time
from pathlib import Path

import pytest

from experiments.bench import gpu_report as gr
from experiments.bench.common import device_slug
from experiments.bench.hlo import kernels_per_iteration, loop_kernels
from tests.in_process import run_as_main

ROOT = Path(__file__).resolve().parents[1]

FAKES = {
    # writes its JSON (no JAX: fast)
    "fake_ok": "import sys, pathlib; pathlib.Path(sys.argv[2], 'fake_ok.json').write_text('{}')",
    "fake_partial": "import sys, pathlib; "
    "pathlib.Path(sys.argv[2], 'fake_partial.json').write_text('{\"complete\": false}')",
    "fake_fail": "print('boom'); raise SystemExit(3)",
    "fake_slow": "import time; time.sleep(60)",
}


@pytest.fixture
def fake_sections(tmp_path, monkeypatch):
    pkg = tmp_path / "fakepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for name, code in FAKES.items():
        (pkg / f"{name}.py").write_text(textwrap.dedent(code) + "\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    sections = tuple(gr.Section(n, f"fakepkg.{n}", 1 if n == "fake_slow" else 30, n) for n in FAKES)
    monkeypatch.setattr(gr, "SECTIONS", sections)
    monkeypatch.setattr(gr, "BY_NAME", {s.name: s for s in sections})
    monkeypatch.setattr(gr, "detect_slug", lambda env: "testdev")
    return tmp_path / "out"


def test_failures_are_isolated_recorded_and_finished_sections_skipped(fake_sections, tmp_path):
    out = fake_sections
    log = gr.main(["--out", str(out), "--no-tables"])
    status = {e["section"]: e["status"] for e in log}
    assert status == {
        "fake_ok": "ok",
        "fake_partial": "ok",
        "fake_fail": "error",
        "fake_slow": "error",
    }
    folder = out / "testdev"
    fail = json.loads((folder / "fake_fail.error.json").read_text())
    assert fail["returncode"] == 3 and not fail["timed_out"] and "boom" in fail["output_tail"]
    slow = json.loads((folder / "fake_slow.error.json").read_text())
    assert slow["timed_out"] and slow["elapsed_s"] < 30  # stopped after 4 x its expected 1 s
    # second call: the finished section is skipped; failed and incomplete ones are retried
    log = gr.main(["--out", str(out), "--no-tables", "--only", "fake_ok,fake_partial,fake_fail"])
    assert [e["status"] for e in log] == ["present", "ok", "error"]
    calls = json.loads((folder / "report.json").read_text())["calls"]
    assert len(calls) == 2


def test_time_budget_skips_sections_that_do_not_fit(fake_sections):
    log = gr.main(["--out", str(fake_sections), "--no-tables", "--time-budget", "10"])
    status = {e["section"]: e["status"] for e in log}
    assert status["fake_ok"] == "skipped_for_time"  # half its expected 30 s > 10 s left
    assert status["fake_slow"] == "error"  # expected 1 s fits: started, stopped


def test_bad_arguments_fail_before_running_anything():
    with pytest.raises(SystemExit, match="unknown section"):
        gr.parse_args(["--only", "rejax_ppo,nope"])
    with pytest.raises(SystemExit, match="time-budget"):
        gr.parse_args(["--time-budget", "0"])
    assert [s.name for s in gr.parse_args(["--only", "pqn,rejax_ppo"]).sections] == [
        "rejax_ppo",
        "pqn",
    ]  # report order, not argument order


def test_every_section_module_exists_and_has_an_expected_time():
    from experiments.bench.common import have

    for s in gr.SECTIONS:
        assert have(s.module), s.module
        assert s.expected_s > 0, s.name


def test_loop_kernel_counts_find_loops_by_trip_count():
    import jax
    import jax.numpy as jnp

    def f(x, w):
        def inner(c, _):
            return jnp.tanh(c @ w) + 1.0, None

        def outer(c, _):
            c = jax.lax.scan(inner, c, None, length=3)[0]
            return jnp.sin(c) @ w, None

        return jax.lax.scan(outer, x, None, length=4)[0].sum()

    counts = loop_kernels(jax.jit(f).lower(jnp.ones((8, 4)), jnp.ones((4, 4))).compile())
    inner, outer = kernels_per_iteration(counts, 3), kernels_per_iteration(counts, 4)
    assert inner is not None and outer is not None
    assert outer > 1 and inner >= 1  # the outer body holds the inner loop plus its own ops
    assert kernels_per_iteration(counts, 99) is None
    for loop in counts["loops"]:  # no conditionals here: the opcodes add up to the kernels
        assert sum(loop["ops"].values()) == loop["kernels"]
    assert next(lp for lp in counts["loops"] if lp["trip_count"] == 4)["ops"]["while"] == 1


# Every light section but dp_solvers (tests/test_dp_bench.py runs it and checks its JSON),
# in two halves so that the two test workers share them.
LIGHT = ("rejax_ppo,rejax_dqn,pqn", "tabular,workflow,vi_unroll,suite")
MJX = "mjx_ppo_ant,mjx_seeds,mjx_ppo_humanoid,mjx_sac,mjx_sac_walker2d,compile_cost,mjx_env,mjx_env_batch"


def run_in_process(section, folder, quick, timeout, env) -> dict:
    """``gr.run_section`` without the subprocess (``run_as_main``), with its outcome rule
    (``gr.outcome``); the subprocess, time cap and error records are tested with the fake
    sections above."""
    t0 = time.perf_counter()
    run_as_main(section.module, ["--out", str(folder)] + ["--quick"] * quick, dict(section.env))
    return {
        "section": section.name,
        "status": gr.outcome(folder, section.name, 0),  # an exception fails the test
        "elapsed_s": round(time.perf_counter() - t0, 1),
    }


def _quick(tmp_path, only, monkeypatch=None):
    docs = tmp_path / "docs"
    docs.mkdir()
    shutil.copy(ROOT / "docs" / "benchmarks.md", docs / "benchmarks.md")
    out = tmp_path / "bench"
    if monkeypatch is not None:
        monkeypatch.setattr(gr, "run_section", run_in_process)
    log = gr.main(["--quick", "--out", str(out), "--only", only, "--docs", str(docs)])
    folder = out / "cpu"
    # --quick sections run as subprocesses on the CPU; in this process (``run_in_process``)
    # on the test process's device, whichever it is (the folder is named "cpu" either way).
    slug = device_slug() if monkeypatch is not None else "cpu"
    for e in log:
        name = e["section"]
        assert e["status"] in ("ok", "skipped"), (name, e, _tail(folder, name))
        if e["status"] == "ok":
            js = json.loads((folder / f"{name}.json").read_text())
            assert js["quick"] and js["device_slug"] == slug and js["elapsed_s"] > 0
        else:  # a missing peer or learner: the reason is recorded
            why = json.loads((folder / f"{name}.skipped.json").read_text())["skipped"]
            assert why.startswith("no ")
    text = (docs / "benchmarks.md").read_text()
    assert "Quick (smoke-test) sizes" in text  # the quick JSON reached the tables
    return log


def _tail(folder: Path, name: str) -> str:
    path = folder / f"{name}.error.json"
    return "\n".join(json.loads(path.read_text())["output_tail"][-30:]) if path.exists() else ""


@pytest.mark.slow
@pytest.mark.parametrize("sections", LIGHT)
def test_quick_report_runs_every_light_section_on_cpu(tmp_path, sections, monkeypatch):
    log = _quick(tmp_path, sections, monkeypatch)
    assert [e["section"] for e in log] == sections.split(",")


def test_light_halves_and_mjx_cover_every_section():
    covered = ",".join(LIGHT).split(",") + MJX.split(",") + ["dp_solvers", "dp_amg"]
    assert sorted(covered) == sorted(s.name for s in gr.SECTIONS)


@pytest.mark.heavy
def test_quick_report_runs_every_mjx_section_on_cpu(tmp_path):
    log = _quick(tmp_path, MJX)
    assert [e["section"] for e in log] == MJX.split(",")


def test_ppo_value_clipping_option_used_by_the_rejax_comparison():
    import jax.numpy as jnp

    from experiments.bench.vs_rejax import ppo_variants
    from jaxrl.agents import ppo

    # by hand: clipped values [0.2, 2.0]; max((V - G)^2, (Vc - G)^2) = [7.84, 0.25]
    loss = ppo.clipped_value_loss(
        jnp.array([1.0, 2.0]), jnp.array([0.0, 2.0]), jnp.array([3.0, 2.5]), 0.2
    )
    assert float(loss) == pytest.approx(0.5 * (7.84 + 0.25) / 2)
    with pytest.raises(ValueError, match="clip_value_loss"):
        ppo.PPOConfig(clip_value_loss="yes")
    assert {"clip_value_loss": True} in ppo_variants()  # the GPU section runs it
