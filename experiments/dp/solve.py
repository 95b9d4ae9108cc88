"""Solve the textbook MDPs by DP, check the books' numbers, and batch-solve Garnet MDPs.

``python -m experiments.dp.solve`` (what ``make run`` runs; well under 2 min on a laptop CPU):

1. For each named problem: the uniform random policy's values (exact solve and iterative
   evaluation), then value iteration, policy iteration and modified policy iteration (values,
   iterations, time after compilation, agreement). Value tables and greedy policies (arrows;
   ties show several arrows) are printed for the gridworlds, and a figure per gridworld (random
   policy values | optimal values with arrows) is saved.
2. Checks against the published figures (Sutton & Barto Fig. 4.1, 3.2, 3.5; Russell & Norvig
   Fig. 17.3), printed as OK / MISMATCH.
3. A batch: ``jax.jit(jax.vmap(value_iteration))`` over ``--batch`` (1000) Garnet MDPs in one
   call, timed against solving a sample of them one call at a time.
4. Accelerated solvers on a slow-mixing open grid (``--accel-grid`` 24 x 24, gamma 0.999,
   float64): value iteration, Anderson VI, anchored VI and Krylov inexact policy iteration to an
   ``eps``-optimal policy (``stop="span"``), each policy's true gap by exact evaluation.

Outputs under ``results/dp_solve/``: ``results.json``, ``results.csv``, ``<problem>.png``.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from envs import tabular as T
from experiments import cli
from experiments.tabular.plotting import grid_table, save_grid_figure
from jaxrl import dp

GRIDS = (
    "sutton_barto_4x4",
    "sutton_barto_5x5",
    "russell_norvig_4x3",
    "lecture_gridworld",
    "cliff_walking",
    "windy_gridworld",
    "frozen_lake",
    "frozen_lake_8x8",
)
OTHERS = ("gamblers_problem", "six_state_decision", "chain")

# Published numbers: (problem, what, state indices, values, tolerance).
TEXTBOOK = (
    ("sutton_barto_4x4", "random", list(range(16)),
     [0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20, -14, 0], 0.5,
     "Sutton & Barto (2018) Fig. 4.1"),
    ("sutton_barto_5x5", "random", [0, 1, 2, 3, 4], [3.3, 8.8, 4.4, 5.3, 1.5], 0.05,
     "Sutton & Barto (2018) Fig. 3.2, top row"),
    ("sutton_barto_5x5", "optimal", [0, 1, 2, 3, 4], [22.0, 24.4, 22.0, 19.4, 17.5], 0.05,
     "Sutton & Barto (2018) Fig. 3.5, top row"),
    ("russell_norvig_4x3", "optimal", [0, 1, 2, 4, 5, 7, 8, 9, 10],
     [0.812, 0.868, 0.918, 0.762, 0.660, 0.705, 0.655, 0.611, 0.388], 5e-4,
     "Russell & Norvig (2020) Fig. 17.3"),
)  # fmt: skip


def timed(fn, *args, repeats: int = 3):
    """(result, compile+first-call seconds, median seconds of ``repeats`` further calls)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return out, first, float(np.median(times))


def solve_problem(name: str, m: int) -> tuple[dict, list[dict]]:
    """Random-policy evaluation and VI/PI/MPI on one problem; returns (arrays, table rows)."""
    mdp = getattr(T, name)()
    S, A, gamma = mdp.num_states, mdp.num_actions, round(float(mdp.gamma), 6)
    uniform = dp.uniform_policy(mdp)
    # Gambler's problem at gamma = 1: the exact solve would meet an improper (stake-0) policy.
    pi_eval = "iterative" if name == "gamblers_problem" else None
    solvers = {
        "value_iteration": lambda x: dp.value_iteration(x),
        "policy_iteration": lambda x: dp.policy_iteration(x, evaluation=pi_eval),
        f"modified_policy_iteration(m={m})": lambda x: dp.modified_policy_iteration(x, m=m),
    }
    rows, out = [], {"mdp": mdp}
    v_rand, _, t_exact = timed(dp.policy_evaluation_exact, mdp, uniform)
    ev, _, t_iter = timed(dp.policy_evaluation, mdp, uniform)
    out["random"] = np.asarray(v_rand)
    for method, res, t in (("random_exact", None, t_exact), ("random_iterative", ev, t_iter)):
        values = np.asarray(v_rand if res is None else res.values)
        rows.append(dict(problem=name, states=S, actions=A, gamma=gamma, method=method,
                         iterations=None if res is None else int(res.iterations),
                         converged=None if res is None else bool(res.converged),
                         delta=None if res is None else float(res.delta), error_bound=None,
                         time_ms=1e3 * t, max_abs_diff=float(np.abs(values - out["random"]).max()),
                         policy_value_gap=None))  # fmt: skip
    results = {method: timed(solve, mdp) for method, solve in solvers.items()}
    ref = np.asarray(results["policy_iteration"][0].values)
    for method, (res, _, t) in results.items():
        # v* - v_policy of the returned policy (exact evaluation; not for the improper stake-0
        # policies of the gambler's problem, whose values are undefined at gamma = 1)
        gap = None
        if name != "gamblers_problem":
            one_hot = jax.nn.one_hot(res.policy, A, dtype=uniform.dtype)  # reuses the compile
            gap = float(np.max(ref - np.asarray(dp.policy_evaluation_exact(mdp, one_hot))))
        rows.append(dict(problem=name, states=S, actions=A, gamma=gamma, method=method,
                         iterations=int(res.iterations), converged=bool(res.converged),
                         delta=float(res.delta), error_bound=float(res.error_bound),
                         time_ms=1e3 * t,
                         max_abs_diff=float(np.abs(np.asarray(res.values) - ref).max()),
                         policy_value_gap=gap))  # fmt: skip
    out["optimal"] = results["value_iteration"][0]
    return out, rows


def check_textbook(arrays: dict) -> list[dict]:
    checks = []
    for name, what, states, want, tol, source in TEXTBOOK:
        if name not in arrays:
            continue
        got = arrays[name]["random"] if what == "random" else arrays[name]["optimal"].values
        got = np.asarray(got)[states]
        err = float(np.abs(got - np.asarray(want)).max())
        checks.append(dict(problem=name, what=what, source=source, max_abs_error=err,
                           tolerance=tol, ok=err <= tol, got=np.round(got, 4).tolist(),
                           want=list(want)))  # fmt: skip
    return checks


def print_grid(name: str, arrays: dict) -> None:
    mdp, opt = arrays["mdp"], arrays["optimal"]
    info = T.problem_grid_info(name)
    term = np.asarray(mdp.terminal)
    print(f"\n== {name}: S={mdp.num_states} A={mdp.num_actions} gamma={float(mdp.gamma):g}")
    print("random policy v:\n" + grid_table(info, arrays["random"], fmt="{:7.2f}"))
    print("optimal v*:\n" + grid_table(info, opt.values, fmt="{:7.3f}"))
    print("greedy policy (all actions within 1e-4 of the best):")
    print(grid_table(info, q=np.asarray(opt.q), terminal=term))


def save_grid(name: str, arrays: dict, out_dir: Path) -> Path:
    mdp, opt = arrays["mdp"], arrays["optimal"]
    info = T.problem_grid_info(name)
    term = np.asarray(mdp.terminal)
    fmt = "{:.1f}" if np.abs(arrays["random"]).max() >= 100 else "{:.2f}"
    panels = [
        dict(values=arrays["random"], terminal=term, title="uniform random policy", fmt=fmt),
        dict(
            values=np.asarray(opt.values),
            q=np.asarray(opt.q),
            terminal=term,
            title="optimal values, greedy actions",
        ),  # fmt: skip
    ]
    return save_grid_figure(out_dir / f"{name}.png", info, panels,
                            suptitle=f"{name} (gamma={float(mdp.gamma):g})")  # fmt: skip


def save_gamblers(arrays: dict, out_dir: Path) -> Path:
    import matplotlib.pyplot as plt

    opt = arrays["optimal"]
    q = np.asarray(opt.q)
    goal = q.shape[0] - 1
    # The problem's docs: stake 0 ties with the optimum at gamma = 1; take argmax over stakes >= 1.
    stakes = 1 + dp.greedy_policy(jnp.asarray(q[:, 1:]), tol=1e-6)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6))
    ax1.plot(np.arange(1, goal), np.asarray(opt.values)[1:goal])  # terminal values are 0
    ax1.set_ylabel("value estimate")
    ax2.step(np.arange(1, goal), np.asarray(stakes)[1:goal], where="mid")
    ax2.set_xlabel("capital")
    ax2.set_ylabel("final policy (stake)")
    fig.suptitle("Gambler's problem, p_h = 0.4 (Sutton & Barto Fig. 4.3)")
    fig.tight_layout()
    path = out_dir / "gamblers_problem.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def batch_garnets(batch: int, S: int, A: int, b: int, gamma: float, sample: int) -> dict:
    """``jit(vmap(value_iteration))`` over ``batch`` Garnets vs ``sample`` single calls."""
    keys = jax.random.split(jax.random.key(0), batch)
    mdps = jax.block_until_ready(jax.vmap(lambda k: T.garnet(k, S, A, b, gamma))(keys))
    solve = jax.jit(jax.vmap(dp.value_iteration))
    res, first, t_batch = timed(solve, mdps)
    single = jax.jit(dp.value_iteration)
    one = jax.tree.map(lambda x: x[0], mdps)
    jax.block_until_ready(single(one))
    t0 = time.perf_counter()
    diffs = []
    for i in range(sample):
        r = jax.block_until_ready(single(jax.tree.map(lambda x, i=i: x[i], mdps)))
        diffs.append(float(jnp.max(jnp.abs(r.values - res.values[i]))))
    t_single = (time.perf_counter() - t0) / sample
    return dict(batch=batch, states=S, actions=A, branching=b, gamma=gamma,
                compile_and_first_call_s=first, batch_call_s=t_batch,
                mdps_per_s=batch / t_batch, single_call_s=t_single, single_calls_timed=sample,
                speedup_vs_loop_of_single_calls=t_single * batch / t_batch,
                converged_fraction=float(np.mean(res.converged)),
                iterations_max=int(res.iterations.max()),
                iterations_mean=float(res.iterations.mean()),
                max_abs_diff_batch_vs_single=max(diffs), device=jax.devices()[0].device_kind,
                dtype=str(res.values.dtype))  # fmt: skip


def accelerated_on_grid(size: int, gamma: float) -> list[dict]:
    """VI vs Anderson / anchored VI and Krylov iPI to an eps-optimal policy (float64)."""
    with jax.enable_x64(True):
        sp = T.open_grid_sparse(size, slip=0.2, gamma=gamma)
        eps = 1e-3 / (1 - gamma)
        mdp = T.to_dense(sp)
        v_star = dp.policy_iteration(mdp).values
        rows = []
        for method, solve in (("value_iteration", dp.value_iteration),
                              ("anderson_value_iteration", dp.anderson_value_iteration),
                              ("anchored_value_iteration", dp.anchored_value_iteration),
                              ("inexact_policy_iteration", dp.inexact_policy_iteration)):  # fmt: skip
            fn = jax.jit(lambda m, solve=solve: solve(m, tol=eps, stop="span"))
            res, _, t = timed(fn, sp, repeats=1)
            gap = float(jnp.max(v_star - dp.policy_evaluation_exact(mdp, res.policy)))
            rows.append(dict(method=method, states=sp.num_states, gamma=gamma, eps=eps,
                             iterations=int(res.iterations),
                             evaluation_sweeps=int(res.evaluation_sweeps),
                             converged=bool(res.converged), error_bound=float(res.error_bound),
                             time_ms=1e3 * t, true_gap=gap))  # fmt: skip
        return rows


def main(argv: list[str] | None = None) -> dict:
    p = cli.parser(__doc__, __spec__.name, out="results/dp_solve")
    p.add_argument("--problems", nargs="*", default=list(GRIDS + OTHERS))
    p.add_argument("--mpi-m", type=int, default=16, help="MPI partial-evaluation sweeps")
    p.add_argument("--batch", type=int, default=1000, help="Garnet MDPs in the vmapped batch")
    p.add_argument("--garnet", type=int, nargs=3, default=(50, 4, 5), metavar=("S", "A", "B"))
    p.add_argument("--garnet-gamma", type=float, default=0.9)
    p.add_argument("--single-sample", type=int, default=20, help="single calls timed")
    p.add_argument("--accel-grid", type=int, default=24, help="open grid side (0: skip)")
    p.add_argument("--accel-gamma", type=float, default=0.999)
    args = p.parse_args(argv)
    out_dir = args.out
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    arrays, rows, figures = {}, [], []
    for name in args.problems:
        arrays[name], r = solve_problem(name, args.mpi_m)
        rows += r
        if name in GRIDS:
            print_grid(name, arrays[name])
            figures.append(str(save_grid(name, arrays[name], out_dir)))
        elif name == "gamblers_problem":
            figures.append(str(save_gamblers(arrays[name], out_dir)))

    print("\n== solvers (time: median of 3 calls after compilation)")
    head = f"{'problem':20s} {'method':34s} {'S':>4s} {'iters':>6s} {'conv':>5s} {'delta':>9s}"
    print(head + f" {'ms':>8s} {'|v-v_PI|':>9s} {'v*-v_pi':>9s}")
    for r in rows:
        it = "" if r["iterations"] is None else str(r["iterations"])
        conv = "" if r["converged"] is None else ("yes" if r["converged"] else "NO")
        delta = "" if r["delta"] is None else f"{r['delta']:.1e}"
        gap = "" if r["policy_value_gap"] is None else f"{r['policy_value_gap']:.1e}"
        print(f"{r['problem']:20s} {r['method']:34s} {r['states']:4d} {it:>6s} {conv:>5s} "
              f"{delta:>9s} {r['time_ms']:8.2f} {r['max_abs_diff']:9.1e} {gap:>9s}")  # fmt: skip

    checks = check_textbook(arrays)
    print("\n== textbook checks")
    for c in checks:
        status = "OK" if c["ok"] else "MISMATCH"
        print(f"{status:8s} {c['problem']:20s} {c['what']:8s} max err {c['max_abs_error']:.2e} "
              f"(tol {c['tolerance']:g}; {c['source']})")  # fmt: skip

    batch = None
    if args.batch > 0:
        S, A, b = args.garnet
        batch = batch_garnets(args.batch, S, A, b, args.garnet_gamma, args.single_sample)
        print(f"\n== vmapped value iteration over {batch['batch']} Garnet({S}, {A}, {b}) MDPs, "
              f"gamma {args.garnet_gamma} ({batch['device']}, {batch['dtype']})")  # fmt: skip
        print(f"one jitted call: {batch['batch_call_s'] * 1e3:.1f} ms "
              f"({batch['mdps_per_s']:.0f} MDPs/s; compile + first call "
              f"{batch['compile_and_first_call_s']:.2f} s); one MDP per call: "
              f"{batch['single_call_s'] * 1e3:.2f} ms -> batch is "
              f"{batch['speedup_vs_loop_of_single_calls']:.1f}x faster than a loop; "
              f"converged {batch['converged_fraction']:.0%}, iterations mean "
              f"{batch['iterations_mean']:.0f} max {batch['iterations_max']}, "
              f"max |batch - single| {batch['max_abs_diff_batch_vs_single']:.1e}")  # fmt: skip

    accel = None
    if args.accel_grid > 0:
        accel = accelerated_on_grid(args.accel_grid, args.accel_gamma)
        print(
            f"\n== accelerated solvers, {args.accel_grid}x{args.accel_grid} open grid, gamma "
            f"{args.accel_gamma}, eps {accel[0]['eps']:.3g} (float64; time after compilation)"
        )
        for r in accel:
            print(f"{r['method']:28s} backups {r['iterations']:6d} + sweeps "
                  f"{r['evaluation_sweeps']:5d}  {r['time_ms']:8.2f} ms  bound "
                  f"{r['error_bound']:.3g}  true gap {r['true_gap']:.2e}  "
                  f"{'OK' if r['true_gap'] <= r['eps'] else 'MISMATCH'}")  # fmt: skip

    summary = dict(device=jax.devices()[0].device_kind, jax=jax.__version__, solvers=rows,
                   textbook=checks, batch=batch, accelerated=accel, figures=figures,
                   wall_s=time.perf_counter() - t_start)  # fmt: skip
    (out_dir / "results.json").write_text(json.dumps(summary, indent=2))
    with open(out_dir / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"\nwrote {out_dir}/results.json, results.csv and {len(figures)} figures "
          f"in {summary['wall_s']:.1f} s")  # fmt: skip
    return summary


if __name__ == "__main__":
    main()
