"""Every deep-RL agent on the classic-control tasks, many seeds at once, with honest statistics.

For each (agent, env) pair of :mod:`experiments.classic_control.configs` the script trains ``--seeds``
seeds as ONE ``jit(vmap)`` program (:func:`jaxrl.workflow.sweep.run_sweep`), evaluates each seed's
final policy greedily on ``--eval-episodes`` episodes inside the same program
(:func:`jaxrl.evaluate.evaluate`), and writes under ``--out``:

* ``curves.csv``: tidy learning curves, one row per (agent, env, seed, point): ``update``
  (1-based count of updates done), ``env_steps`` and ``episode_return``, the mean of the
  per-update training returns over ``--curve-points`` equal bins of updates (NaN where no
  episode ended in the bin);
* ``<agent>_<env>.json``: final greedy eval return over seeds (mean, stderr, 95% bootstrap
  CI, IQM with its CI, per-seed values), final training return, wall-clock, compile time,
  env steps/s, the config and the device; ``summary.json`` holds them all;
* ``<env>.png``: learning curves per env, one line per agent, mean over seeds with a 95%
  bootstrap band (a seed with no episode end in a bin keeps its previous value);
* ``table.md``: the Markdown table that is also printed.

Compile time is what JAX reports for tracing, lowering and XLA compilation
(``jax.monitoring``) during the pair's call; the rest of the call is the run time that
``env_steps/s`` divides by (it includes the final evaluation: ``max_steps`` more sequential
env steps). ``--workers K`` runs K pairs at once in threads, so that one pair's tracing and
compilation overlap another's run (their timings then overlap too); ``--dry-run`` prints
each pair's budget and sequential work without training.

    python -m experiments.classic_control.suite --quick --seeds 2            # CPU smoke run
    python -m experiments.classic_control.suite --agents ppo dqn --envs CartPole-v1
    python -m experiments.classic_control.suite --gpu                         # 16 seeds, full
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

import envs
from experiments import cli
from experiments.classic_control.configs import SuiteEntry, select, sequential_work
from jaxrl.algorithms import get_algorithm
from jaxrl.evaluate import evaluate
from jaxrl.training import Trainer
from jaxrl.workflow.runs import iqm_ci, plain, write_json
from jaxrl.workflow.stats import aggregate
from jaxrl.workflow.sweep import run_sweep

CURVE_COLUMNS = ("agent", "env", "seed", "update", "env_steps", "episode_return")
_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


# --------------------------------------------------------------------------- one program


class _EvalCarry(NamedTuple):
    train: Any  # the agent's own carry
    eval_key: jax.Array


def with_final_evaluation(
    trainer: Trainer,
    act: Callable[..., jax.Array],
    env: Any,
    env_params: Any,
    num_episodes: int,
    max_steps: int,
) -> Trainer:
    """``trainer`` whose result is ``{"env_steps", "episode_return": [U], "eval_return",
    "eval_length": [num_episodes]}``: its metrics and a greedy evaluation of the final carry
    (``act(carry, obs)``, the agent's ``make_policy``), all inside the one program."""

    def init(key: jax.Array) -> _EvalCarry:
        key_train, key_eval = jax.random.split(key)
        return _EvalCarry(trainer.init(key_train), key_eval)

    def update(carry: _EvalCarry) -> tuple[_EvalCarry, dict[str, jax.Array]]:
        train, metrics = trainer.update(carry.train)
        return carry._replace(train=train), metrics

    def finalize(carry: _EvalCarry, metrics: dict[str, jax.Array]) -> dict[str, jax.Array]:
        result = evaluate(
            lambda obs, key: act(carry.train, obs),
            env,
            env_params,
            carry.eval_key,
            num_episodes,
            max_steps,
        )
        return {
            "env_steps": metrics["env_steps"],
            "episode_return": metrics["episode_return"],
            "eval_return": result.returns,
            "eval_length": result.lengths,
        }

    return Trainer(init, update, trainer.num_updates, finalize)


class _CompileTimer:
    """Seconds JAX spends tracing, lowering and compiling in this thread while the context
    is open (JAX compiles synchronously in the calling thread, so pairs run by several
    ``--workers`` are timed apart)."""

    def __enter__(self) -> _CompileTimer:
        self.seconds = 0.0
        self.thread = threading.get_ident()
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        return self

    def _listen(self, event: str, duration: float, **_: Any) -> None:
        if event in _COMPILE_EVENTS and threading.get_ident() == self.thread:
            self.seconds += duration

    def __exit__(self, *exc: Any) -> None:
        jax.monitoring.unregister_event_duration_listener(self._listen)


@dataclasses.dataclass
class PairResult:
    entry: SuiteEntry
    config: Any
    num_seeds: int
    values: dict[str, np.ndarray]  # env_steps/episode_return [S, U], eval_* [S, E]
    wall_seconds: float
    compile_seconds: float

    @property
    def run_seconds(self) -> float:
        return max(self.wall_seconds - self.compile_seconds, 1e-9)

    @property
    def env_steps(self) -> np.ndarray:
        """Final env steps per seed ``[S]``."""
        return self.values["env_steps"][:, -1]


def run_pair(
    entry: SuiteEntry, num_seeds: int, quick: bool, eval_episodes: int, base_seed: int = 0
) -> PairResult:
    """Train ``num_seeds`` seeds of ``entry`` as one program and evaluate them."""
    config = entry.get(quick)
    env, env_params = envs.make(entry.env)
    algorithm = get_algorithm(entry.agent)
    act = algorithm.make_policy(config, env, env_params)
    max_steps = int(env_params.max_steps_in_episode)
    # The trainer is built here, outside the traced program: make_train may build
    # wrappers that inspect the action space with Python control flow (RescaleAction),
    # which jaxrl.workflow.sweep.config_fn (make_train inside the trace) cannot do.
    trainer = with_final_evaluation(
        algorithm.make_train(config, env, env_params),
        act,
        env,
        env_params,
        eval_episodes,
        max_steps,
    )

    def fn(key: jax.Array, hparams: dict[str, jax.Array]) -> dict[str, jax.Array]:
        del hparams  # seeds only: no grid
        return trainer(key)

    t0 = time.perf_counter()
    with _CompileTimer() as timer:
        result = run_sweep(fn, None, num_seeds, base_seed=base_seed, chunk_size=num_seeds)
    wall = time.perf_counter() - t0
    values = {k: np.asarray(v) for k, v in result.values.items()}
    return PairResult(entry, config, num_seeds, values, wall, timer.seconds)


# --------------------------------------------------------------------------- statistics


def bin_curves(
    env_steps: np.ndarray, returns: np.ndarray, points: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``[S, U]`` per-update curves -> ``(update [B], env_steps [S, B], return [S, B])`` over
    ``B = min(points, U)`` equal bins of updates: the last update and env steps of each bin
    and the NaN-ignoring mean return in it."""
    num_updates = env_steps.shape[1]
    bins = np.array_split(np.arange(num_updates), min(points, num_updates))
    last = np.asarray([b[-1] for b in bins])
    with np.errstate(invalid="ignore"), _quiet():
        ret = np.stack([np.nanmean(returns[:, b], axis=1) for b in bins], axis=1)
    return last + 1, env_steps[:, last], ret


def forward_fill(x: np.ndarray) -> np.ndarray:
    """``[S, B]`` with each NaN replaced by the last non-NaN value before it in its row
    (leading NaNs stay)."""
    index = np.where(np.isnan(x), 0, np.arange(x.shape[1]))
    np.maximum.accumulate(index, axis=1, out=index)
    return np.take_along_axis(x, index, axis=1)


class _quiet:
    """Silence NumPy's 'mean of empty slice' warnings (NaN is the intended answer)."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


def curve_rows(result: PairResult, points: int) -> list[tuple]:
    update, steps, ret = bin_curves(
        result.values["env_steps"], result.values["episode_return"], points
    )
    e = result.entry
    return [
        (e.agent, e.env, s, int(update[j]), int(steps[s, j]), float(ret[s, j]))
        for s in range(steps.shape[0])
        for j in range(update.size)
    ]


def summarize(result: PairResult, fraction: float = 0.1) -> dict[str, Any]:
    """The JSON summary of one pair (see the module docstring)."""
    per_seed = result.values["eval_return"].mean(axis=1)  # [S]
    agg = aggregate(per_seed)
    iqm_lo, iqm_hi = iqm_ci(per_seed)
    ret = result.values["episode_return"]
    tail = max(1, round(ret.shape[1] * fraction))
    with _quiet():
        train_final = np.nanmean(ret[:, -tail:], axis=1)
    e = result.entry
    steps = result.env_steps
    return {
        "agent": e.agent,
        "env": e.env,
        "num_seeds": result.num_seeds,
        "env_steps": int(steps.max()),
        "num_updates": int(ret.shape[1]),
        "eval": {
            "episodes_per_seed": int(result.values["eval_return"].shape[1]),
            "mean": float(agg.mean),
            "stderr": float(agg.stderr),
            "ci95": [float(agg.ci_low), float(agg.ci_high)],
            "iqm": float(agg.iqm),
            "iqm_ci95": [iqm_lo, iqm_hi],
            "min": float(per_seed.min()),
            "max": float(per_seed.max()),
            "per_seed": per_seed.tolist(),
        },
        "train_final_return": {
            "fraction_of_updates": fraction,
            "mean": float(np.nanmean(train_final)) if np.any(~np.isnan(train_final)) else None,
            "per_seed": [None if np.isnan(x) else float(x) for x in train_final],
        },
        "target": e.target,
        "reached_target": None if e.target is None else bool(agg.mean >= e.target),
        "wall_seconds": result.wall_seconds,
        "compile_seconds": result.compile_seconds,
        "run_seconds": result.run_seconds,
        "env_steps_per_second": float(steps.sum() / result.run_seconds),
        "device": str(jax.devices()[0].device_kind),
        "backend": jax.default_backend(),
        "config": {type(result.config).__name__: plain(dataclasses.asdict(result.config))},
        "note": e.note,
    }


def markdown_table(summaries: Sequence[dict[str, Any]]) -> str:
    head = (
        "| agent | env | seeds | env steps | eval return (95% CI) | IQM | train return "
        "| target | compile s | run s | steps/s |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for s in summaries:
        ev = s["eval"]
        tr = s["train_final_return"]["mean"]
        target = "" if s["target"] is None else f"{s['target']:g}"
        if s["reached_target"] is not None:
            target += " ✓" if s["reached_target"] else " ✗"
        rows.append(
            f"| {s['agent']} | {s['env']} | {s['num_seeds']} | {s['env_steps']:,} "
            f"| {ev['mean']:.1f} [{ev['ci95'][0]:.1f}, {ev['ci95'][1]:.1f}] | {ev['iqm']:.1f} "
            f"| {'n/a' if tr is None else f'{tr:.1f}'} | {target} | {s['compile_seconds']:.1f} "
            f"| {s['run_seconds']:.1f} | {s['env_steps_per_second']:,.0f} |"
        )
    return head + "\n".join(rows) + "\n"


def plan_table(entries: Sequence[SuiteEntry], quick: bool) -> str:
    """Markdown: each pair's budget, updates and sequential work (see ``sequential_work``)."""
    lines = [
        "| agent | env | config | env steps | updates | env-step iterations | grad steps |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        config = e.get(quick)
        env_iters, grads = sequential_work(config)
        steps = getattr(config, "total_timesteps", None)
        steps = f"{steps:,}" if steps else f"{config.total_episodes:,} episodes"
        lines.append(
            f"| {e.agent} | {e.env} | {type(config).__name__} | {steps} | "
            f"{config.num_updates:,} | {env_iters:,} | {grads:,} |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- outputs


def write_curves(path: Path, rows: Sequence[tuple]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CURVE_COLUMNS)
        writer.writerows(rows)


def plot_env(env: str, results: Sequence[PairResult], points: int, path: Path) -> None:
    """Mean training return over seeds against env steps, with 95% bootstrap bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for r in results:
        _, steps, ret = bin_curves(r.values["env_steps"], r.values["episode_return"], points)
        # A seed whose bin saw no episode end keeps its last value, so every bin averages
        # the same seeds (long episodes end in different bins for different seeds).
        agg = aggregate(forward_fill(ret), axis=0)
        ok = ~np.isnan(agg.mean)  # before any seed's first episode
        x = steps.mean(axis=0)[ok]
        label = f"{r.entry.agent} ({r.num_seeds} seeds)"
        (line,) = ax.plot(x, agg.mean[ok], label=label)
        ax.fill_between(x, agg.ci_low[ok], agg.ci_high[ok], color=line.get_color(), alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("training episode return")
    ax.set_title(f"{env}: mean and 95% bootstrap CI over seeds")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def _file_name(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


# --------------------------------------------------------------------------- CLI


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = cli.parser(
        __doc__,
        __spec__.name,
        out="results/classic_control_suite",
        quick="small budgets (CPU smoke runs)",
    )
    p.add_argument("--agents", nargs="+", default=None, help="subset of agents (default: all)")
    p.add_argument("--envs", nargs="+", default=None, help="subset of envs (default: all)")
    p.add_argument("--seeds", type=int, default=None, help="seeds per pair (default 4; --gpu 16)")
    p.add_argument("--gpu", action="store_true", help="preset: 16 seeds, full budgets")
    p.add_argument("--eval-episodes", type=int, default=32, help="greedy episodes per seed")
    p.add_argument("--curve-points", type=int, default=200, help="points per learning curve")
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="pairs traced, compiled and run concurrently in threads (default 1; --gpu 4); "
        "with more than 1 the per-pair timings overlap",
    )
    p.add_argument(
        "--dry-run", action="store_true", help="list the pairs and their budgets; train nothing"
    )
    args = p.parse_args(argv)
    if args.gpu and args.quick:
        p.error("--gpu runs the full budgets; drop --quick")
    if args.seeds is None:
        args.seeds = 16 if args.gpu else 4
    if args.workers is None:
        args.workers = 4 if args.gpu else 1
    for name in ("seeds", "eval_episodes", "curve_points", "workers"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    args = parse_args(argv)
    try:
        entries = select(args.agents, args.envs)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    budget = "quick" if args.quick else "full"
    if args.dry_run:
        print(plan_table(entries, args.quick))
        return []
    out = args.out
    os.makedirs(out, exist_ok=True)
    print(
        f"{len(entries)} pairs x {args.seeds} seeds, {budget} budgets, {args.workers} "
        f"worker(s), on "
        f"{jax.devices()[0].device_kind} ({jax.default_backend()})",
        flush=True,
    )
    results, summaries, rows = [], [], []
    t_all = time.perf_counter()
    pool = ThreadPoolExecutor(args.workers)
    futures = [
        pool.submit(run_pair, entry, args.seeds, args.quick, args.eval_episodes, args.base_seed)
        for entry in entries
    ]
    for entry, future in zip(entries, futures, strict=True):
        r = future.result()
        s = summarize(r)
        results.append(r)
        summaries.append(s)
        rows.extend(curve_rows(r, args.curve_points))
        write_json(out / _file_name(f"{entry.agent}_{entry.env}.json"), s)
        ev = s["eval"]
        print(
            f"  {entry.agent:>9} {entry.env:<25} eval {ev['mean']:9.1f} "
            f"[{ev['ci95'][0]:.1f}, {ev['ci95'][1]:.1f}]  compile {r.compile_seconds:5.1f}s  "
            f"run {r.run_seconds:6.1f}s  {s['env_steps_per_second']:,.0f} steps/s",
            flush=True,
        )
    pool.shutdown()
    total = time.perf_counter() - t_all
    write_curves(out / "curves.csv", rows)
    for env in dict.fromkeys(e.env for e in entries):
        plot_env(
            env,
            [r for r in results if r.entry.env == env],
            args.curve_points,
            out / _file_name(f"{env}.png"),
        )
    table = markdown_table(summaries)
    (out / "table.md").write_text(table)
    write_json(
        out / "summary.json",
        {"budget": budget, "num_seeds": args.seeds, "total_seconds": total, "pairs": summaries},
    )
    print()
    print(table)
    print(f"total {total:.1f}s; results in {out}/")
    return summaries


if __name__ == "__main__":
    main()
