"""The dp_solvers benchmark runs end to end at --quick sizes and writes the documented JSON."""

import json

from experiments.bench.dp_solvers import GAMMAS, render_dp_solvers
from tests.in_process import run_as_main

SOLVERS = {"VI", "PI", "MPI(m=32)", "iPI-GMRES", "anchored VI", "Anderson VI"}


def test_quick_run_writes_json(tmp_path):
    run_as_main("experiments.bench.dp_solvers", ["--quick", "--out", str(tmp_path)])
    js = json.loads((tmp_path / "dp_solvers.json").read_text())
    assert js["complete"] and js["quick"] and js["device"]
    assert js["parts_done"] == ["sparse_vs_dense", "big", "eps_optimal"]
    rows = [r for r in js["eps_optimal"] if "skipped" not in r]
    seen = {(r["problem"], r["gamma"], r["solver"]) for r in rows}
    problems = {r["problem"] for r in js["eps_optimal"]}
    assert len(problems) == 3
    for p in problems:  # nothing skipped at quick sizes
        for g in GAMMAS:
            assert {s for q, gg, s in seen if q == p and gg == g} >= SOLVERS, (p, g)
    for r in rows:
        assert r["seconds"] > 0 and r["iterations"] >= 1 and r["backups"] >= r["iterations"] - 1
        if r.get("true_gap") is not None and r["solver"] != "pymdptoolbox VI":
            # the span certificate: converged solvers (PI: exact at a stable policy) are eps-optimal
            if r["converged"]:
                assert r["true_gap"] <= r["eps"], r
            if r["converged"] and r["solver"] != "PI":
                assert r["true_gap"] <= r["error_bound"] + 1e-9, r
        if r["solver"] == "VI" and r["converged"]:  # stopped at the first bound below its eps
            assert r["eps"] / 2 < r["error_bound"] < r["eps"], r
    big = js["big"]
    assert big["runs"] and all(r["converged"] for r in big["runs"]), big
    assert big["estimate"]["total_bytes"] > 0 and big["largest_S_vi"] > big["S"]
    svd = js["sparse_vs_dense"]
    assert len(svd["rows"]) == len(js["config"]["unrolls"]) + 1 and svd["ratio_best"] > 0
    assert set(js["targets"]) == {"best_vs_vi_0.999", "best_vs_vi_0.9999", "vs_pymdptoolbox",
                                  "big_under_60s", "sparse_vs_dense"}  # fmt: skip
    for t in js["targets"].values():
        assert t["status"] in ("met", "missed", "pending")
    text = render_dp_solvers(js)
    assert "| grid 8x8 | 0.99 | Anderson VI |" in text and "| target |" in text
