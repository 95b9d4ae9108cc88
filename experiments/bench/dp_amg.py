"""Section ``dp_amg``: AMG-preconditioned iPI from the uniform policy vs VI, Anderson VI, iPI.

    python -m experiments.bench.dp_amg --out DIR [--quick]

Writes ``DIR/dp_amg.json`` (``rows`` and ``targets``), rewritten after every problem
(``"complete": false`` until the end). Every run is ``stop="span"`` to
``tol = eps = 1e-3 / (1 - gamma)`` (rewards in [0, 1]); seconds exclude compilation
(AOT-compiled, ``tol`` traced). Solvers: ``VI``, ``Anderson VI``, ``iPI-GMRES`` (no
preconditioner, from ``v0 = 0``) and ``iPI-AMG`` (``preconditioner="amg", start="uniform"``)
whose hierarchy (:func:`jaxrl.dp.amg_setup`, policy-independent) is built by its own program
and timed apart (``setup_s``; ``seconds`` is the solve given the hierarchy). Iteration caps
come from a measured backup time (``run_budget_s`` per run, ``vi_budget_s`` for VI, the
reference of the speed-ups): ``converged: false`` means "not within the cap".

Problems, in order (float64 unless said): the open grid (``open_grid_sparse``, slip 0.2, goal
in the centre) at ``grid_gammas``; a sparse Garnet; the ``toolbox`` problems (a 64 x 64 grid
and a Garnet(4096), dense, where pymdptoolbox's ``ValueIteration`` runs, extrapolated from a
few timed sweeps when its run would exceed ``toolbox_budget_s``; the true gap of every policy
there by exact evaluation); the big grid (4096 x 4096, gamma 0.999); the largest sparse MDPs
the memory estimate lets fit in float32 at gamma 0.99 (a Garnet with A = 4, b = 8 for VI,
the largest square open grid for iPI-AMG). Full size on one H100: at most about 7 minutes by
the caps and compile times (an estimate, not a measurement).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp

from envs import tabular as T
from experiments.bench.common import (
    SectionArgs,
    have,
    median_time,
    section_main,
    target,
    write_partial,
)
from experiments.bench.dp_solvers import backup_seconds, toolbox_run
from jaxrl import dp

NAME = "dp_amg"
FULL = dict(grid=1024, grid_gammas=(0.999, 0.9999), garnet=(2**20, 4, 8), garnet_gamma=0.999,
            toolbox=(("grid", 64), ("garnet", 4096)), toolbox_gammas=(0.999, 0.9999),
            big_grid=4096, big_gamma=0.999, run_budget_s=10.0, vi_budget_s=15.0,
            toolbox_budget_s=3.0, largest=None)  # fmt: skip
QUICK = dict(grid=32, grid_gammas=(0.999, 0.9999), garnet=(2**10, 4, 8), garnet_gamma=0.999,
             toolbox=(("grid", 16),), toolbox_gammas=(0.999,), big_grid=48, big_gamma=0.999,
             run_budget_s=2.0, vi_budget_s=4.0, toolbox_budget_s=0.5,
             largest=dict(S_vi=2**12, S_amg=64 * 64))  # fmt: skip
# largest=None: the sizes the memory estimate lets fit on the device
INNER = 200  # unpreconditioned GMRES steps per inner solve (cap), as in dp_solvers
AMG_INNER = 400  # preconditioned GMRES steps per inner solve (cap)
AMG_OUTER = 50  # outer iterations of iPI-AMG (cap; it needs 5-20)
SOLVERS = ("VI", "Anderson VI", "iPI-GMRES", "iPI-AMG")
CAP_KEY = {"VI": "VI", "Anderson VI": "acc", "iPI-GMRES": "iPI", "iPI-AMG": "amg"}


def solver_fns(caps: dict) -> dict:
    """``{name: fn(mdp, tol, hierarchy) -> DPResult}``."""
    return {
        "VI": lambda m, tol, h: dp.value_iteration(m, tol, caps["VI"], "span"),
        "Anderson VI": lambda m, tol, h: dp.anderson_value_iteration(
            m, tol=tol, max_iters=caps["acc"], stop="span"
        ),
        "iPI-GMRES": lambda m, tol, h: dp.inexact_policy_iteration(
            m, tol, caps["iPI"], "span", inner_max_iters=INNER
        ),
        "iPI-AMG": lambda m, tol, h: dp.inexact_policy_iteration(
            m, tol, caps["amg"], "span", inner_max_iters=AMG_INNER, preconditioner="amg",
            start="uniform", hierarchy=h,
        ),
    }  # fmt: skip


def caps_for(t_backup: float, A: int, cfg: dict) -> dict:
    n = max(10, int(cfg["run_budget_s"] / max(t_backup, 1e-7)))
    return dict(VI=max(10, int(cfg["vi_budget_s"] / max(t_backup, 1e-7))), acc=n,
                iPI=max(5, int(n / (1 + INNER / A))), amg=AMG_OUTER)  # fmt: skip


def make(kind: str, size, gamma: float):
    if kind == "grid":
        return T.open_grid_sparse(size, slip=0.2, gamma=gamma)
    S, A, b = size
    return T.garnet_sparse(jax.random.key(2), S, A, b, gamma)


def name_of(kind: str, size) -> str:
    return (
        f"grid {size}x{size}" if kind == "grid" else f"garnet {size[0]} (A={size[1]}, b={size[2]})"
    )


def solve_rows(mdp, problem: str, names, cfg: dict, exact: bool = False) -> list[dict]:
    """One row per solver on ``mdp`` (its ``gamma``), the AMG set-up timed apart."""
    S, A = mdp.num_states, mdp.num_actions
    gamma = float(mdp.gamma)
    eps = 1e-3 / (1 - gamma)
    tol = jnp.asarray(eps, mdp.gamma.dtype)
    t_backup = backup_seconds(mdp)
    caps = caps_for(t_backup, A, cfg)
    fns = solver_fns(caps)
    setup = jax.jit(dp.amg_setup)
    t0 = time.perf_counter()
    setup_c = setup.lower(mdp).compile()
    setup_compile_s = time.perf_counter() - t0
    hierarchy = jax.block_until_ready(setup_c(mdp))
    setup_s, hierarchy = median_time(lambda: setup_c(mdp), 3)
    v_star = dense = None
    if exact:
        dense = mdp if isinstance(mdp, T.TabularMDP) else T.to_dense(mdp)
        v_star = dp.policy_iteration(dense).values
    rows = []
    common = dict(problem=problem, gamma=f"{gamma:g}")  # text: the table prints it as given
    for name in names:
        t0 = time.perf_counter()
        c = jax.jit(fns[name]).lower(mdp, tol, hierarchy).compile()
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = jax.block_until_ready(c(mdp, tol, hierarchy))
        seconds = time.perf_counter() - t0
        if seconds < 0.2:
            seconds, res = median_time(lambda c=c: c(mdp, tol, hierarchy), 3)
        row = dict(common, solver=name, seconds=seconds,
                   setup_s=setup_s if name == "iPI-AMG" else None,
                   iterations=int(res.iterations), evaluation_sweeps=int(res.evaluation_sweeps),
                   converged=bool(res.converged), error_bound=float(res.error_bound),
                   true_gap=None, S=S, eps=eps,
                   compile_s=compile_s + (setup_compile_s if name == "iPI-AMG" else 0),
                   backup_ms=1e3 * t_backup, max_iters=caps[CAP_KEY[name]])  # fmt: skip
        if exact:
            gap = float(jnp.max(v_star - dp.policy_evaluation_exact(dense, res.policy)))
            row.update(true_gap=gap, certified=gap <= eps)
        rows.append(row)
        del c, res
    if exact and have("mdptoolbox"):
        vi_backups = next(r["iterations"] for r in rows if r["solver"] == "VI")
        tb = toolbox_run(dense, gamma, eps, cfg["toolbox_budget_s"], vi_backups)
        pol = tb.pop("policy", None)
        if pol is not None:
            gap = float(jnp.max(v_star - dp.policy_evaluation_exact(dense, jnp.asarray(pol))))
            tb.update(true_gap=gap, certified=gap <= eps)
        tb.pop("backups", None)
        if tb.get("extrapolated"):  # the table shows the solver's name, not this flag
            tb["solver"] += " (extrapolated)"
        rows.append(dict(common, setup_s=None, **tb, S=S, eps=eps))
    return rows


def largest_fitting(A: int, K: int, solver: str, free: int, **kw) -> int:
    lo, hi = 1, 2**40
    while hi - lo > 1:
        mid = (lo + hi) // 2
        est = dp.memory_estimate(mid, A, K, solver, **kw).total_bytes
        lo, hi = (mid, hi) if est <= 0.9 * free else (lo, mid)
    return lo


def largest_rows(cfg: dict) -> tuple[list[dict], dict]:
    """The largest Garnet (VI, Anderson VI) and open grid (iPI-AMG) that fit, float32,
    gamma 0.99 (``cfg["largest"]`` fixes the sizes instead)."""
    free = dp.device_free_bytes()
    if cfg["largest"] is None:
        S_vi = largest_fitting(4, 8, "value_iteration", free, builder="garnet_sparse")
        S_amg = largest_fitting(4, 3, "inexact_policy_iteration", free,
                                builder="open_grid_sparse", preconditioner="amg")  # fmt: skip
    else:
        S_vi, S_amg = cfg["largest"]["S_vi"], cfg["largest"]["S_amg"]
    side = math.isqrt(S_amg)
    info = dict(free_bytes=free, largest_S_vi=S_vi, largest_S_amg=S_amg, amg_grid=side)
    rows = []
    gamma = 0.99
    for kind, size, names in (("garnet", (S_vi, 4, 8), ("VI", "Anderson VI")),
                              ("grid", side, ("iPI-AMG",))):  # fmt: skip
        t0 = time.perf_counter()
        mdp = jax.block_until_ready(make(kind, size, gamma))
        build_s = time.perf_counter() - t0
        for r in solve_rows(mdp, name_of(kind, size) + " (largest, float32)", names, cfg):
            rows.append(dict(r, build_s=build_s, part="largest"))
        del mdp
    return rows, info


def targets(rows: list[dict], cfg: dict, quick: bool) -> dict:
    note = "quick sizes, not the target sizes" if quick else None
    out = {}

    def find(problem, gamma, solver):
        return next((r for r in rows if r["problem"] == problem and r["gamma"] == f"{gamma:g}"
                     and r["solver"] == solver), None)  # fmt: skip

    grid = name_of("grid", cfg["grid"])
    for gamma, goal in zip(cfg["grid_gammas"], (10.0, 50.0), strict=False):
        vi, new = find(grid, gamma, "VI"), find(grid, gamma, "iPI-AMG")
        ok = vi is not None and new is not None and new["converged"]
        ratio = vi["seconds"] / (new["seconds"] + new["setup_s"]) if ok else None
        lower = bool(ok and not vi["converged"])  # VI hit its cap: a lower bound
        met = None if ratio is None else (ratio >= goal if (ratio >= goal or not lower) else None)
        out[f"amg_vs_vi_{gamma}"] = target(
            f"{grid}, gamma {gamma}: VI time / iPI-AMG time (set-up included)", f">= {goal:g}x",
            ratio, met, lower_bound=lower, note=note)  # fmt: skip
    big = [r for r in rows if r.get("part") == "largest" and r["converged"]]
    best = min(big, key=lambda r: r["seconds"] + (r["setup_s"] or 0)) if big else None
    S = max((r["S"] for r in rows if r.get("part") == "largest"), default=None)
    value = best["seconds"] + (best["setup_s"] or 0) if best else None
    out["largest_under_30s"] = target(
        f"largest sparse MDP that fits (S={S}) to eps-optimal, best solver", "< 30 s", value,
        None if value is None else value < 30, solver=best["solver"] if best else None,
        note=note)  # fmt: skip
    ratios = []
    for r in rows:
        if not r["solver"].startswith("pymdptoolbox") or r["S"] < 4096:
            continue
        ours = [x for x in rows if x["problem"] == r["problem"] and x["gamma"] == r["gamma"]
                and not x["solver"].startswith("pymdptoolbox") and x["converged"]]  # fmt: skip
        if ours:
            ratios.append(r["seconds"] / min(x["seconds"] + (x["setup_s"] or 0) for x in ours))
    out["vs_pymdptoolbox"] = target(
        "min over problems with S >= 4096 of pymdptoolbox time / best jaxrl time", ">= 100x",
        min(ratios) if ratios else None, (min(ratios) >= 100) if ratios else None,
        note=note or (None if ratios else "pymdptoolbox not run"))  # fmt: skip
    return out


def run(args: SectionArgs) -> dict:
    cfg = QUICK if args.quick else FULL
    rows: list[dict] = []
    notes: list[str] = []
    result = dict(complete=False, config=dict(cfg), rows=rows, notes=notes)
    if not have("mdptoolbox"):
        notes.append("pymdptoolbox is not installed here: its rows are skipped")

    def save(what: str):
        result["targets"] = targets(rows, cfg, args.quick)
        write_partial(args, NAME, result)
        print(f"[{NAME}] {what} done", flush=True)

    with jax.enable_x64(True):
        base = make("grid", cfg["grid"], cfg["grid_gammas"][0])
        for gamma in cfg["grid_gammas"]:
            mdp = base.replace(gamma=jnp.asarray(gamma, base.gamma.dtype))
            rows += solve_rows(mdp, name_of("grid", cfg["grid"]), SOLVERS, cfg)
            save(f"grid gamma {gamma}")
        del base, mdp
        gar = make("garnet", cfg["garnet"], cfg["garnet_gamma"])
        rows += solve_rows(gar, name_of("garnet", cfg["garnet"]), SOLVERS, cfg)
        save("garnet")
        del gar
        for kind, size in cfg["toolbox"]:
            sz = size if kind == "grid" else (size, 4, 4)
            for gamma in cfg["toolbox_gammas"]:
                sp = make(kind, sz, gamma)
                mdp = (
                    T.to_dense(sp)
                    if kind == "grid"
                    else T.garnet(jax.random.key(2), size, 4, 4, gamma)
                )
                rows += solve_rows(mdp, name_of(kind, sz) + " dense", SOLVERS, cfg, exact=True)
                save(f"{kind} {size} gamma {gamma}")
        big = make("grid", cfg["big_grid"], cfg["big_gamma"])
        rows += solve_rows(big, name_of("grid", cfg["big_grid"]), SOLVERS, cfg)
        save("big grid")
        del big
    try:
        big_rows, info = largest_rows(cfg)
        rows += big_rows
        result["largest"] = info
    except (ValueError, RuntimeError) as err:  # out of memory or refused by the check
        result["largest"] = dict(error=str(err)[:500])
    save("largest")
    result["complete"] = True
    result["targets"] = targets(rows, cfg, args.quick)
    return result


if __name__ == "__main__":
    section_main(NAME, run)
