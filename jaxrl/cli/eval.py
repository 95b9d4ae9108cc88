"""Trained policies from a run directory: ``jaxrl eval RUN_DIR`` and :func:`load_policy`.

The run's final carries (``final/chunk_NNNN``, or the chunk of checkpoint step ``K``) are
restored as the run's own programs build them (``SegmentedSweep.abstract_carry``), and each
run's greedy policy is the learner's ``make_policy(config, env, env_params)`` act with
``key=None`` at that run's grid point. Evaluation rolls out ``episodes`` parallel episodes per
run (:func:`jaxrl.evaluate.evaluate`), run ``r`` with ``fold_in(key(seed), r)``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class _Run:
    """What loading a run directory's policies needs."""

    rd: Any  # RunDir
    spec: Any  # RunSpec
    seg: Any  # SegmentedSweep (not compiled)
    config: Any  # the base config
    make_policy: Any
    env: Any
    env_params: Any


def _open(run_dir: str | Path) -> _Run:
    from jaxrl.cli.args import resolve_algorithm
    from jaxrl.cli.build import base_config, build_sweep, make_env, policy_maker
    from jaxrl.workflow.runs import RunDir, RunSpec, load_config_file

    rd = RunDir(run_dir)
    if not rd.config.is_file():
        raise ValueError(f"{rd.path} is not a jaxrl run directory (no config.yaml)")
    data = load_config_file(rd.config)
    spec = RunSpec(**data)
    config = base_config(spec)
    env, env_params = make_env(spec.env, spec.env_kwargs)
    algo = resolve_algorithm(spec.algo)
    return _Run(rd, spec, build_sweep(spec, config), config, policy_maker(algo), env, env_params)


def _train_carry(carry: Any) -> Any:
    """The learner's own carry (a :func:`~jaxrl.evaluate.with_evaluation` carry unwrapped)."""
    from jaxrl.evaluate import EvalCarry

    return carry.train if isinstance(carry, EvalCarry) else carry


def _load_chunk(run: _Run, chunk: int, checkpoint: int | None) -> tuple[Any, np.ndarray]:
    """``(carry [n, ...] on one device, flat run indices [n])`` of a chunk."""
    import jax

    from jaxrl.workflow.checkpoint import Checkpointer, load_tree

    seg = run.seg
    inputs = seg.inputs(chunk)
    runs = np.asarray(inputs.runs)
    abstract = seg.abstract_carry(inputs)
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    if checkpoint is None:
        n = len(runs)
        target = jax.tree.map(
            lambda s: jax.ShapeDtypeStruct((n, *s.shape[1:]), s.dtype, sharding=device), abstract
        )
        return load_tree(run.rd.final_dir(chunk), target), runs
    ckpt = Checkpointer(run.rd.checkpoints, None)
    try:
        carry, _, _ = ckpt.restore(abstract, checkpoint)
    finally:
        ckpt.close()
    return jax.tree.map(lambda x: x[: len(runs)], carry), runs


def _chunks_of(run: _Run, checkpoint: int | None) -> list[int]:
    from jaxrl.workflow.checkpoint import Checkpointer

    plan = run.seg.plan
    if checkpoint is None:
        missing = [c for c in range(plan.num_chunks) if not run.rd.final_dir(c).is_dir()]
        if missing:
            raise ValueError(
                f"{run.rd.path} has no final parameters of chunk(s) {missing} (an unfinished "
                "run, or --no-save-final): evaluate a checkpoint with --checkpoint STEP"
            )
        return list(range(plan.num_chunks))
    if not run.rd.checkpoints.is_dir():
        raise ValueError(f"{run.rd.path} has no checkpoints")
    ckpt = Checkpointer(run.rd.checkpoints, None)
    try:
        return [int(ckpt.read_meta(checkpoint)["chunk"])]
    finally:
        ckpt.close()


def _point_values(run: _Run, runs: np.ndarray) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Structural values of the runs' group and their numeric values ``{name: [n]}``."""
    from jaxrl.workflow.sweep import points

    plan = run.seg.plan
    pts = points(plan.grid)
    configs = runs // plan.num_seeds
    static = {n: pts[int(configs[0])][n] for n in plan.structural}
    numeric = {n: np.asarray([pts[int(c)][n] for c in configs], np.float32) for n in plan.numeric}
    return static, numeric


def _evaluate_chunk(run: _Run, carry, runs, episodes: int, seed: int, max_steps: int):
    import jax

    from jaxrl.evaluate import evaluate

    static, numeric = _point_values(run, runs)

    def one(carry, hparams, run_index):
        cfg = dataclasses.replace(run.config, **static, **hparams)
        act = run.make_policy(cfg, run.env, run.env_params)
        train = _train_carry(carry)
        key = jax.random.fold_in(jax.random.key(seed), run_index)
        result = evaluate(
            lambda obs, _key: act(train, obs, None), run.env, run.env_params, key, episodes,
            max_steps,
        )  # fmt: skip
        return result.returns

    returns = jax.jit(jax.vmap(one))(carry, numeric, np.asarray(runs, np.int32))
    return np.asarray(returns, np.float64)  # [n, episodes]


def evaluate_run(
    run_dir: str | Path,
    episodes: int = 100,
    checkpoint: int | None = None,
    seed: int = 0,
    max_steps: int = 1000,
    out: str | Path | None = None,
) -> dict[str, Any]:
    """Evaluate every run's greedy policy; writes and returns the ``eval.json`` record."""
    from jaxrl.config import check_positive_int
    from jaxrl.workflow.runs import write_json
    from jaxrl.workflow.summary import diverged_runs, summarize, tidy_metrics

    check_positive_int("--episodes", episodes)
    check_positive_int("--max-steps", max_steps)
    run = _open(run_dir)
    plan = run.seg.plan
    per_run = np.full(plan.total, np.nan)
    for c in _chunks_of(run, checkpoint):
        carry, runs = _load_chunk(run, c, checkpoint)
        per_run[runs] = _evaluate_chunk(run, carry, runs, episodes, seed, max_steps).mean(1)
    done = ~np.isnan(per_run)
    runs = np.flatnonzero(done)
    columns = tidy_metrics(plan.grid, plan.num_seeds, {"eval": per_run[runs][:, None]}, runs=runs)
    try:  # the training run's divergence flags, where there are metrics
        table = run.rd.read_metrics()
        bad = diverged_runs(table) if "diverged" in table else None
    except ValueError:
        bad = None
    if bad is not None:
        flag = bad[columns["config"], columns["seed"]]
        columns["diverged"] = flag
    rows = summarize(columns, tuple(plan.grid), metric="eval", fraction=1.0)
    result = {
        "run_dir": str(run.rd.path),
        "source": "final" if checkpoint is None else f"checkpoint {checkpoint}",
        "episodes": episodes,
        "max_steps": max_steps,
        "seed": seed,
        "policy": "greedy (make_policy act with key=None)",
        "configs": rows,
        "runs": [
            {
                "run": int(r),
                "config": int(r // plan.num_seeds),
                "seed": int(r % plan.num_seeds),
                "mean_return": float(per_run[r]),
            }
            for r in runs
        ],  # fmt: skip
        "grid": {k: list(v) for k, v in plan.grid.items()},
    }
    write_json(Path(out) if out is not None else run.rd.eval_json, result)
    return result


def format_eval(result: dict[str, Any]) -> str:
    from jaxrl.workflow.summary import format_summary

    names = tuple(result["grid"])
    table = format_summary(result["configs"], names, "eval return")
    return (
        f"{result['run_dir']}: {result['source']}, greedy policy, {result['episodes']} episodes "
        f"per run\n{table}"
    )


def load_policy(run_dir: str | Path, run: int = 0, checkpoint: int | None = None):
    """``policy(obs, key=None) -> action`` of run ``run`` (flat index: ``config * num_seeds +
    seed``) of a run directory: its final parameters (or checkpoint step ``checkpoint``);
    greedy when ``key`` is None, the learner's exploring policy with a key. Jitted."""
    import jax

    r = _open(run_dir)
    plan = r.seg.plan
    if not 0 <= run < plan.total:
        raise ValueError(f"run must be in [0, {plan.total}), got {run}")
    chunk = next(c for c in range(plan.num_chunks) if run in set(plan.chunk_runs(c).tolist()))
    if checkpoint is not None and _chunks_of(r, checkpoint) != [chunk]:
        raise ValueError(f"Checkpoint {checkpoint} does not hold run {run}")
    carry, runs = _load_chunk(r, chunk, checkpoint)
    i = int(np.flatnonzero(runs == run)[0])
    static, numeric = _point_values(r, np.asarray([run]))
    values = {k: float(v[0]) for k, v in numeric.items()}
    act = r.make_policy(dataclasses.replace(r.config, **static, **values), r.env, r.env_params)
    train = _train_carry(jax.tree.map(lambda x: x[i], carry))

    @jax.jit
    def policy(obs, key=None):
        return act(train, obs, key)

    return policy


__all__ = ["evaluate_run", "format_eval", "load_policy"]
