"""Section ``dp_solvers``: DP solvers to an epsilon-optimal policy, 16.8M states, sparse vs dense.

    python -m experiments.bench.dp_solvers --out DIR [--quick]

Writes ``DIR/dp_solvers.json`` after every part (``"complete": false`` until the end), so a run
cut short keeps what it measured. Parts, in the order they run (3, 2, 1):

1. ``eps_optimal`` (float64): VI, PI, MPI (m=32), inexact PI (GMRES), anchored VI and Anderson
   VI with ``stop="span"`` and ``tol = eps = 1e-3 / (1 - gamma)`` (0.1 % of the value scale;
   rewards in [0, 1]) at gamma 0.99 / 0.999 / 0.9999 on a slow-mixing open grid (48 x 48 and
   1024 x 1024, sparse ``open_grid_sparse``) and a fast-mixing dense Garnet(2048, 4, 4).
   Seconds exclude compilation (AOT-compiled, one program per problem and solver, gamma is
   traced); ``backups`` = optimality backups + evaluation sweeps / A (one evaluation sweep
   reads ``1/A`` of the model). Every solver has an iteration cap sized from a measured
   backup time so that a slow one cannot blow the time (``converged: false`` then means "did
   not converge within ``max_iters``"). Where ``S <= exact_max_S`` the certificate is checked:
   ``true_gap = max(v* - v_pi)`` by exact (dense, float64) evaluation, ``v*`` from policy
   iteration. pymdptoolbox's ``ValueIteration`` (same span rule, float64, host CPU) runs on the
   dense models up to ``toolbox_max_S`` states when installed, extrapolated from a timed
   few sweeps when its run would exceed its budget. Problems run in the order listed in the
   config (the 1024 x 1024 grid of the speed-up targets first); a (problem, gamma) group is
   not started after ``total_budget_s`` (recorded as skipped), and the JSON is rewritten after
   every group. Full size: about 2 minutes on an H100 by the caps (estimated, not measured).
2. ``big``: Garnet(2^24, 4, 8) (and the 4096 x 4096 open grid) built on device after a memory
   check, solved to an epsilon-optimal policy in float32 (gamma 0.99); the largest ``S`` the
   memory estimate lets fit.
3. ``sparse_vs_dense``: one Garnet(4096, 4, 8), dense vs sparse, library value iteration
   ``stop="none"`` ms per sweep for ``unroll`` in 1, 8, 32, and a bare fused ``fori_loop``
   sweep (``unroll=8``, no stop statistics) as the floor. ``ratio_best`` compares the best
   library rows (``ratio_fused`` the bare sweeps).

``render_dp_solvers(json) -> str`` renders the Markdown tables (``experiments/bench/make_tables.py``).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from envs import tabular as T
from experiments.bench.common import (
    SectionArgs,
    have,
    median_time,
    section_main,
    target,
    write_partial,
)
from jaxrl import dp
from jaxrl.dp.backup import q_from

NAME = "dp_solvers"
GAMMAS = (0.99, 0.999, 0.9999)
FULL = dict(problems=(("grid", 1024), ("grid", 48), ("garnet", 2048)), run_budget_s=3.0,
            vi_ref_budget_s=12.0, total_budget_s=90.0, exact_max_S=2304, toolbox_max_S=2304,
            toolbox_budget_s=3.0,
            big_S=2**24, big_grid=4096, big_budget_s=60.0, svd_S=4096, svd_sweeps=200,
            unrolls=(1, 8, 32), best_grid=1024)  # fmt: skip
# quick: tiny budgets (caps of a few hundred ms per run) and one unroll (each is a program)
QUICK = dict(problems=(("grid", 16), ("grid", 8), ("garnet", 64)), run_budget_s=0.1,
             vi_ref_budget_s=0.2, total_budget_s=600.0, exact_max_S=256, toolbox_max_S=256, toolbox_budget_s=0.1,
             big_S=2**12, big_grid=32, big_budget_s=5.0, svd_S=256, svd_sweeps=20,
             unrolls=(1,), best_grid=16)  # fmt: skip
MPI_M = 32
INNER = 200  # Krylov matvecs per inner solve (cap)
PI_EVAL = 500  # sweeps per iterative PI evaluation (cap)
PI_TOL = 1e-3  # PI's tolerance, relative to the span threshold eps (1 - gamma)


# ----------------------------------------------------------------------------- problems


def make_problem(kind: str, size: int, gamma: float):
    if kind == "grid":
        return T.open_grid_sparse(size, slip=0.2, gamma=gamma)
    return T.garnet(jax.random.key(2), size, 4, 4, gamma)


def problem_name(kind: str, size: int) -> str:
    return f"grid {size}x{size}" if kind == "grid" else f"garnet {size}"


CAP_KEY = {"VI": "VI", "PI": "PI", f"MPI(m={MPI_M})": "MPI", "iPI-GMRES": "iPI",
           "anchored VI": "acc", "Anderson VI": "acc"}  # fmt: skip


def solvers(max_iters: dict) -> dict:
    """``{name: fn(mdp, tol) -> DPResult}`` with per-solver iteration caps (keys of
    :data:`CAP_KEY`); ``tol`` is an argument, so one compiled program serves every gamma."""
    mi = max_iters
    return {
        "VI": lambda m, tol: dp.value_iteration(m, tol, mi["VI"], "span"),
        # PI stops on a stable policy; its tol also ends each iterative evaluation, which must
        # be far tighter than eps for the policy to be eps-optimal
        "PI": lambda m, tol: dp.policy_iteration(
            m, tol * (1 - m.gamma) * PI_TOL, mi["PI"], eval_max_iters=PI_EVAL
        ),
        f"MPI(m={MPI_M})": lambda m, tol: dp.modified_policy_iteration(
            m, MPI_M, tol, mi["MPI"], "span"
        ),
        "iPI-GMRES": lambda m, tol: dp.inexact_policy_iteration(
            m, tol, mi["iPI"], "span", inner_max_iters=INNER
        ),
        "anchored VI": lambda m, tol: dp.anchored_value_iteration(m, tol, mi["acc"], "span"),
        "Anderson VI": lambda m, tol: dp.anderson_value_iteration(
            m, tol=tol, max_iters=mi["acc"], stop="span"
        ),
    }


def caps(t_backup: float, budget_s: float, A: int, vi_budget_s: float) -> dict:
    """Iteration caps so that each run's worst case is about ``budget_s`` (plain VI, the
    reference of the speed-up targets: ``vi_budget_s``)."""
    n = max(10, int(budget_s / max(t_backup, 1e-7)))
    return dict(VI=max(10, int(vi_budget_s / max(t_backup, 1e-7))), acc=n,
                MPI=max(5, int(n / (1 + (MPI_M - 1) / A))),
                iPI=max(5, int(n / (1 + INNER / A))), PI=max(5, int(n / (1 + PI_EVAL / A))))  # fmt: skip


def backup_seconds(mdp) -> float:
    n = 20
    f = jax.jit(lambda m: dp.value_iteration(m, max_iters=n, stop="none").values)
    jax.block_until_ready(f(mdp))
    t, _ = median_time(lambda: f(mdp), 3)
    return t / n


def exact_values(mdp, policy):
    return dp.policy_evaluation_exact(mdp, policy)


# ----------------------------------------------------------------------------- part 1


def toolbox_run(dense, gamma: float, eps: float, budget_s: float, vi_backups: int) -> dict:
    """pymdptoolbox ValueIteration (float64, host) on the dense model; extrapolated if slow."""
    import mdptoolbox.mdp

    P = np.transpose(np.asarray(dense.P, np.float64), (1, 0, 2))
    P = np.ascontiguousarray(P / P.sum(-1, keepdims=True))
    r = np.asarray(dense.expected_reward(), np.float64)
    probe = mdptoolbox.mdp.ValueIteration(P, r, gamma, epsilon=eps)
    probe.max_iter, probe.thresh = 3, -1.0
    t0 = time.perf_counter()
    probe.run()
    per_sweep = (time.perf_counter() - t0) / 3
    row = dict(solver="pymdptoolbox VI", error_bound=None, evaluation_sweeps=0)
    if per_sweep * vi_backups <= budget_s:
        vi = mdptoolbox.mdp.ValueIteration(P, r, gamma, epsilon=eps)
        vi.max_iter = 10**7
        t0 = time.perf_counter()
        vi.run()
        row.update(seconds=time.perf_counter() - t0, iterations=int(vi.iter), converged=True,
                   backups=float(vi.iter), policy=np.asarray(vi.policy, np.int32),
                   extrapolated=False)  # fmt: skip
    else:  # same stopping rule as our VI: its sweep count is ours
        row.update(seconds=per_sweep * vi_backups, iterations=vi_backups, converged=None,
                   backups=float(vi_backups), extrapolated=True)  # fmt: skip
    return row


def eps_optimal(cfg: dict, clock, notes: list, rows: list, save) -> list[dict]:
    """Appends to ``rows`` and calls ``save()`` after every (problem, gamma) group."""
    toolbox = have("mdptoolbox")
    if not toolbox:
        notes.append("pymdptoolbox is not installed here: its rows are skipped")
    with jax.enable_x64(True):
        for kind, size in cfg["problems"]:
            base = jax.block_until_ready(make_problem(kind, size, GAMMAS[0]))
            S, A = base.num_states, base.num_actions
            t_backup = backup_seconds(base)
            ref = (kind, size) == ("grid", cfg["best_grid"])
            mx = caps(t_backup, cfg["run_budget_s"], A,
                      cfg["vi_ref_budget_s"] if ref else cfg["run_budget_s"])  # fmt: skip
            compiled = {}
            for gamma in GAMMAS:
                mdp = base.replace(gamma=jnp.asarray(gamma, base.gamma.dtype))
                eps = 1e-3 / (1 - gamma)
                common = dict(problem=problem_name(kind, size), S=S, A=A, gamma=gamma, eps=eps,
                              sparse=isinstance(mdp, T.SparseMDP), backup_ms=1e3 * t_backup)  # fmt: skip
                if clock() > cfg["total_budget_s"]:
                    rows.append(dict(common, solver="*", skipped="time budget"))
                    continue
                exact = cfg["exact_max_S"] >= S
                dense = T.to_dense(mdp) if exact and isinstance(mdp, T.SparseMDP) else mdp
                v_star = dp.policy_iteration(dense).values if exact else None
                tol = jnp.asarray(eps, base.gamma.dtype)
                for name, fn in solvers(mx).items():
                    if name not in compiled:
                        t0 = time.perf_counter()
                        compiled[name] = jax.jit(fn).lower(mdp, tol).compile()
                        compile_s = time.perf_counter() - t0
                    else:
                        compile_s = 0.0
                    t0 = time.perf_counter()
                    res = jax.block_until_ready(compiled[name](mdp, tol))
                    seconds = time.perf_counter() - t0
                    if seconds < 0.2:  # cheap: median of 3 more
                        seconds, res = median_time(lambda c=compiled[name]: c(mdp, tol), 3)
                    row = dict(common, solver=name, seconds=seconds, compile_s=compile_s,
                               iterations=int(res.iterations),
                               evaluation_sweeps=int(res.evaluation_sweeps),
                               backups=int(res.iterations) + int(res.evaluation_sweeps) / A,
                               converged=bool(res.converged), error_bound=float(res.error_bound),
                               max_iters=mx[CAP_KEY[name]])  # fmt: skip
                    if exact:
                        gap = float(jnp.max(v_star - exact_values(dense, res.policy)))
                        row.update(true_gap=gap, certified=gap <= eps)
                    rows.append(row)
                if toolbox and cfg["toolbox_max_S"] >= S:
                    vi_backups = next(r["iterations"] for r in rows[::-1] if r["solver"] == "VI")
                    tb = toolbox_run(dense, gamma, eps, cfg["toolbox_budget_s"], vi_backups)
                    pol = tb.pop("policy", None)
                    if pol is not None and exact:
                        gap = float(jnp.max(v_star - exact_values(dense, jnp.asarray(pol))))
                        tb.update(true_gap=gap, certified=gap <= eps)
                    rows.append(dict(common, **tb))
                save()
    return rows


# ----------------------------------------------------------------------------- part 2


def largest_fitting_S(A: int, K: int, solver: str, free: int, headroom: float = 0.9) -> int:
    lo, hi = 1, 2**40
    while hi - lo > 1:
        mid = (lo + hi) // 2
        fits = dp.memory_estimate(mid, A, K, solver, builder="garnet_sparse").total_bytes
        lo, hi = (mid, hi) if fits <= headroom * free else (lo, mid)
    return lo


def big(cfg: dict, clock) -> dict:
    S, A, K, gamma = cfg["big_S"], 4, 8, 0.99
    eps = 1e-3 / (1 - gamma)
    free = dp.device_free_bytes()
    out = dict(S=S, A=A, K=K, gamma=gamma, eps=eps, dtype="float32", free_bytes=free, runs=[])
    est = dp.memory_estimate(S, A, K, "anderson_value_iteration", builder="garnet_sparse")
    out["estimate"] = est._asdict()
    out["largest_S_vi"] = largest_fitting_S(A, K, "value_iteration", free)
    out["largest_S_anderson"] = largest_fitting_S(A, K, "anderson_value_iteration", free)
    dp.check_memory(est)  # ValueError before allocating if it cannot fit
    specs = [("garnet", S), ("grid", cfg["big_grid"])]
    for kind, size in specs:
        if clock() > cfg["total_budget_s"]:
            out["runs"].append(dict(problem=problem_name(kind, size), skipped="time budget"))
            continue
        t0 = time.perf_counter()
        if kind == "garnet":
            mdp = jax.block_until_ready(T.garnet_sparse(jax.random.key(0), S, A, K, gamma))
        else:
            mdp = jax.block_until_ready(T.open_grid_sparse(size, gamma=gamma))
        build_s = time.perf_counter() - t0
        names = ("VI", "Anderson VI", "iPI-GMRES") if kind == "garnet" else ("Anderson VI",)
        fns = solvers(dict(VI=20_000, acc=20_000, MPI=1000, iPI=500, PI=50))
        tol = jnp.asarray(eps, mdp.gamma.dtype)
        for name in names:
            t0 = time.perf_counter()
            c = jax.jit(fns[name]).lower(mdp, tol).compile()
            compile_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = jax.block_until_ready(c(mdp, tol))
            out["runs"].append(dict(problem=problem_name(kind, size), S=mdp.num_states,
                                    solver=name, build_s=build_s, compile_s=compile_s,
                                    seconds=time.perf_counter() - t0,
                                    iterations=int(res.iterations),
                                    evaluation_sweeps=int(res.evaluation_sweeps),
                                    converged=bool(res.converged),
                                    error_bound=float(res.error_bound)))  # fmt: skip
            del c, res
        del mdp
    return out


# ----------------------------------------------------------------------------- part 3


def sweep_ms(model, sweeps: int, unroll: int) -> float:
    f = jax.jit(
        lambda m: dp.value_iteration(m, max_iters=sweeps, stop="none", unroll=unroll).values
    )
    jax.block_until_ready(f(model))
    t, _ = median_time(lambda: f(model), 3)
    return 1e3 * t / sweeps


def fused_sweep_ms(model, sweeps: int, unroll: int = 8) -> float:
    """Bare sweeps ``v <- max_a q(v)`` in one ``fori_loop`` (no stop statistics): the floor."""

    @jax.jit
    def f(m):
        r = m.expected_reward()
        body = lambda _, v: jnp.max(q_from(m, r, v), axis=-1)  # noqa: E731
        return jax.lax.fori_loop(0, sweeps, body, jnp.zeros(m.num_states, r.dtype), unroll=unroll)

    jax.block_until_ready(f(model))
    t, _ = median_time(lambda: f(model), 3)
    return 1e3 * t / sweeps


def sparse_vs_dense(cfg: dict) -> dict:
    S, A, b = cfg["svd_S"], 4, 8
    sp = jax.block_until_ready(T.garnet_sparse(jax.random.key(1), S, A, b, 0.99))
    dense = jax.block_until_ready(T.garnet(jax.random.key(1), S, A, b, 0.99))
    rows = [dict(unroll=u, dense_ms=sweep_ms(dense, cfg["svd_sweeps"], u),
                 sparse_ms=sweep_ms(sp, cfg["svd_sweeps"], u)) for u in cfg["unrolls"]]  # fmt: skip
    n = cfg["svd_sweeps"]
    rows.append(dict(unroll="fused 8", dense_ms=fused_sweep_ms(dense, n),
                     sparse_ms=fused_sweep_ms(sp, n)))  # fmt: skip
    best_dense = min(r["dense_ms"] for r in rows[:-1])
    best_sparse = min(r["sparse_ms"] for r in rows[:-1])
    return dict(S=S, A=A, b=b, sweeps=cfg["svd_sweeps"], rows=rows,
                ratio_at_unroll1=rows[0]["dense_ms"] / rows[0]["sparse_ms"],
                ratio_best=best_dense / best_sparse,
                ratio_fused=rows[-1]["dense_ms"] / rows[-1]["sparse_ms"])  # fmt: skip


# ----------------------------------------------------------------------------- targets


def _time(rows, problem, gamma, solver):
    for r in rows:
        if r["problem"] == problem and r["gamma"] == gamma and r.get("solver") == solver:
            return r
    return None


def targets(result: dict, cfg: dict, quick: bool) -> dict:
    rows = result.get("eps_optimal", [])
    note = "quick sizes, not the target sizes" if quick else None
    out = {}
    grid = problem_name("grid", cfg["best_grid"])
    for gamma, goal in ((0.999, 10.0), (0.9999, 50.0)):
        vi = _time(rows, grid, gamma, "VI")
        cands = [r for r in rows if r["problem"] == grid and r["gamma"] == gamma
                 and r.get("converged") and r.get("solver") not in ("VI", "pymdptoolbox VI")]  # fmt: skip
        if vi is None or not cands:
            out[f"best_vs_vi_{gamma}"] = target(f"{grid}, gamma {gamma}: best / VI", f">= {goal}x",
                                                None, None, note=note)  # fmt: skip
            continue
        best = min(cands, key=lambda r: r["seconds"])
        ratio = vi["seconds"] / best["seconds"]
        lower = not vi["converged"]  # VI hit its cap: the ratio is a lower bound
        out[f"best_vs_vi_{gamma}"] = target(
            f"{grid}, gamma {gamma}: VI time / best ({best['solver']})", f">= {goal}x", ratio,
            ratio >= goal if (ratio >= goal or not lower) else None, lower_bound=lower,
            note=note)  # fmt: skip
    tb = [r for r in rows if r.get("solver") == "pymdptoolbox VI"]
    ratios = []
    for r in tb:
        cands = [x for x in rows if x["problem"] == r["problem"] and x["gamma"] == r["gamma"]
                 and x.get("converged") and x.get("solver") != "pymdptoolbox VI"]  # fmt: skip
        if cands:
            ratios.append(r["seconds"] / min(x["seconds"] for x in cands))
    out["vs_pymdptoolbox"] = target("min over problems of pymdptoolbox time / best jaxrl time",
                                    ">= 100x", min(ratios) if ratios else None,
                                    (min(ratios) >= 100) if ratios else None, note=note or (
                                        None if ratios else "pymdptoolbox not run"))  # fmt: skip
    runs = [r for r in result.get("big", {}).get("runs", []) if r.get("converged")
            and r["S"] == cfg["big_S"]]  # fmt: skip
    best = min(runs, key=lambda r: r["seconds"]) if runs else None
    out["big_under_60s"] = target(f"S={cfg['big_S']} to eps-optimal (solve s, best solver)",
                                  "< 60 s", best["seconds"] if best else None,
                                  (best["seconds"] < 60) if best else None,
                                  solver=best["solver"] if best else None, note=note)  # fmt: skip
    svd = result.get("sparse_vs_dense")
    out["sparse_vs_dense"] = target(f"single sparse S={cfg['svd_S']} b=8 sweep vs dense",
                                    ">= 10x", svd["ratio_best"] if svd else None,
                                    (svd["ratio_best"] >= 10) if svd else None, note=note)  # fmt: skip
    return out


# ----------------------------------------------------------------------------- main


def run(args: SectionArgs) -> dict:
    cfg = QUICK if args.quick else FULL
    t_start = time.perf_counter()

    def clock():
        return time.perf_counter() - t_start

    notes: list[str] = []
    # the device, JAX version and elapsed time are the section's (common.meta)
    result: dict = dict(complete=False, config={k: v for k, v in cfg.items()}, notes=notes)

    def save(part: str):
        result.setdefault("parts_done", []).append(part)
        result["targets"] = targets(result, cfg, args.quick)
        write_partial(args, NAME, result)
        print(f"[{NAME}] {part} done at {clock():.1f} s", flush=True)

    result["sparse_vs_dense"] = sparse_vs_dense(cfg)
    save("sparse_vs_dense")
    try:  # before the long part, so that the time guard cannot skip the headline problem
        result["big"] = big(cfg, clock)
    except ValueError as err:  # the memory check refused: record it
        result["big"] = dict(error=str(err))
    save("big")
    result["eps_optimal"] = []
    eps_optimal(cfg, clock, notes, result["eps_optimal"], lambda: write_partial(args, NAME, result))
    save("eps_optimal")
    result["complete"] = True
    result["targets"] = targets(result, cfg, args.quick)
    return result


# ----------------------------------------------------------------------------- render


def _f(x, spec=".3g"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return format(x, spec) if isinstance(x, float) else str(x)


def render_dp_solvers(js: dict) -> str:
    """Markdown tables of a ``dp_solvers.json``."""
    out = [f"Device: **{js.get('device', '?')}**, jax {js.get('jax', '?')}."]
    head = "| problem | gamma | solver | seconds | backups | iters | converged | bound | true gap |"
    lines = [head, "|" + "---|" * 9]
    for r in js.get("eps_optimal", []):
        if "skipped" in r:
            lines.append(f"| {r['problem']} | {r['gamma']} | {r['solver']} | skipped: "
                         f"{r['skipped']} | | | | | |")  # fmt: skip
            continue
        secs = _f(r["seconds"]) + (" (extrapolated)" if r.get("extrapolated") else "")
        conv = _f(r["converged"]) if r["converged"] is not None else "-"
        if r["converged"] is False:
            conv = f"no (cap {r.get('max_iters')})"
        lines.append(f"| {r['problem']} | {r['gamma']} | {r['solver']} | {secs} | "
                     f"{_f(float(r['backups']), '.0f')} | {r['iterations']} | {conv} | "
                     f"{_f(r.get('error_bound'))} | {_f(r.get('true_gap'))} |")  # fmt: skip
    out.append("\n".join(lines))
    b = js.get("big", {})
    if b.get("runs"):
        rows = ["| problem | S | solver | build s | compile s | solve s | backups | converged | "
                "bound |", "|" + "---|" * 9]  # fmt: skip
        for r in b["runs"]:
            if "skipped" in r:
                rows.append(f"| {r['problem']} | | skipped: {r['skipped']} | | | | | | |")
                continue
            rows.append(f"| {r['problem']} | {r['S']:,} | {r['solver']} | {_f(r['build_s'])} | "
                        f"{_f(r['compile_s'])} | {_f(r['seconds'])} | {r['iterations']} | "
                        f"{_f(r['converged'])} | {_f(r['error_bound'])} |")  # fmt: skip
        out.append("\n".join(rows))
        out.append(f"Largest S fitting (memory estimate, A=4, K=8, float32): value iteration "
                   f"{b['largest_S_vi']:,}, Anderson VI {b['largest_S_anderson']:,} "
                   f"({b['free_bytes'] / 2**30:.1f} GiB free).")  # fmt: skip
    elif b.get("error"):
        out.append(f"16.8M-state problem: {b['error']}")
    svd = js.get("sparse_vs_dense")
    if svd:
        rows = [
            "| unroll | dense ms/sweep | sparse ms/sweep | dense / sparse |",
            "|---|---|---|---|",
        ]
        rows += [f"| {r['unroll']} | {_f(r['dense_ms'])} | {_f(r['sparse_ms'])} | "
                 f"{r['dense_ms'] / r['sparse_ms']:.1f}x |" for r in svd["rows"]]  # fmt: skip
        out.append(
            f"Garnet(S={svd['S']}, A={svd['A']}, b={svd['b']}), one MDP:\n" + "\n".join(rows)
        )
    tg = js.get("targets", {})
    if tg:
        rows = ["| target | goal | value | status |", "|---|---|---|---|"]
        for t in tg.values():
            val = _f(t["value"]) + (" (lower bound)" if t.get("lower_bound") else "")
            rows.append(f"| {t['label']} | {t['goal']} | {val} | {t['status']} |")
        out.append("\n".join(rows))
    if js.get("notes"):
        out.append("Notes: " + "; ".join(js["notes"]) + ".")
    return "\n\n".join(out)


if __name__ == "__main__":
    section_main(NAME, run)
