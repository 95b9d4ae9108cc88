"""Trained policies from a run directory: :func:`load_policy` and :func:`evaluate_run`
(``jaxrl eval RUN_DIR``).

A run directory's programs are rebuilt from its ``config.yaml`` (:mod:`jaxrl.workflow.build`);
its final carries (``final/chunk_NNNN``, or the chunk of checkpoint step ``K``) are restored as
those programs build them (``SegmentedSweep.abstract_carry``), and each run's greedy policy is
the learner's ``make_policy(config, env, env_params)`` act with ``key=None`` at that run's grid
point. Evaluation rolls out ``episodes`` parallel episodes per run
(:func:`jaxrl.evaluate.evaluate`), run ``r`` with ``fold_in(key(seed), r)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxrl.algorithms import Act, get_algorithm
from jaxrl.config import check_positive_int, with_numeric
from jaxrl.evaluate import EvalCarry, evaluate
from jaxrl.workflow.atomic_io import write_json
from jaxrl.workflow.build import base_config, build_sweep, make_env, policy_maker
from jaxrl.workflow.checkpoint import Checkpointer, load_tree
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.spec import RunSpec
from jaxrl.workflow.summary import diverged_runs, format_summary, summarize, tidy_metrics
from jaxrl.workflow.sweep import SegmentedSweep, points


@dataclasses.dataclass(frozen=True)
class TrainedRun:
    """A run directory's programs rebuilt from its ``config.yaml`` (nothing compiled)."""

    rd: RunDir
    spec: RunSpec
    seg: SegmentedSweep
    config: Any  # the learner's base config
    make_policy: Callable[[Any, Any, Any], Act]
    env: Any
    env_params: Any

    @classmethod
    def open(cls, run_dir: str | Path) -> TrainedRun:
        rd = RunDir(run_dir)
        spec = RunSpec(**rd.read_spec())
        config = base_config(spec)
        env, env_params = make_env(spec.env, spec.env_kwargs)
        make_policy = policy_maker(get_algorithm(spec.algo))
        return cls(rd, spec, build_sweep(spec, config), config, make_policy, env, env_params)

    def chunks(self, checkpoint: int | None) -> list[int]:
        """The chunks whose final parameters (or checkpoint step ``checkpoint``) there are."""
        plan = self.seg.plan
        if checkpoint is None:
            missing = [c for c in range(plan.num_chunks) if not self.rd.final_dir(c).is_dir()]
            if missing:
                raise ValueError(
                    f"{self.rd.path} has no final parameters of chunk(s) {missing} (an "
                    "unfinished run, or --no-save-final): evaluate a checkpoint with "
                    "--checkpoint STEP"
                )
            return list(range(plan.num_chunks))
        if not self.rd.checkpoints.is_dir():
            raise ValueError(f"{self.rd.path} has no checkpoints")
        ckpt = Checkpointer(self.rd.checkpoints, None)
        try:
            return [int(ckpt.read_meta(checkpoint)["chunk"])]
        finally:
            ckpt.close()

    def load_chunk(self, chunk: int, checkpoint: int | None) -> tuple[Any, np.ndarray]:
        """``(carry [n, ...] on one device, flat run indices [n])`` of a chunk."""
        inputs = self.seg.inputs(chunk)
        runs = np.asarray(inputs.runs)
        abstract = self.seg.abstract_carry(inputs)
        device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        if checkpoint is None:
            n = len(runs)
            target = jax.tree.map(
                lambda s: jax.ShapeDtypeStruct((n, *s.shape[1:]), s.dtype, sharding=device),
                abstract,
            )
            return load_tree(self.rd.final_dir(chunk), target), runs
        ckpt = Checkpointer(self.rd.checkpoints, None)
        try:
            carry, _, _ = ckpt.restore(abstract, checkpoint)
        finally:
            ckpt.close()
        return jax.tree.map(lambda x: x[: len(runs)], carry), runs

    def point_values(self, runs: np.ndarray) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Structural values of the runs' group and their numeric values ``{name: [n]}``."""
        plan = self.seg.plan
        pts = points(plan.grid)
        configs = runs // plan.num_seeds
        static = {n: pts[int(configs[0])][n] for n in plan.structural}
        numeric = {
            n: np.asarray([pts[int(c)][n] for c in configs], np.float32) for n in plan.numeric
        }
        return static, numeric


def _train_carry(carry: Any) -> Any:
    """The learner's own carry (a :func:`~jaxrl.evaluate.with_evaluation` carry unwrapped)."""
    return carry.train if isinstance(carry, EvalCarry) else carry


def _evaluate_chunk(
    run: TrainedRun, carry: Any, runs: np.ndarray, episodes: int, seed: int, max_steps: int
) -> np.ndarray:
    """Returns ``[n, episodes]`` of the greedy policies of a chunk's runs ``runs [n]``."""
    static, numeric = run.point_values(runs)

    def one(carry, hparams, run_index):
        # traced numeric values into the concrete config, no validation under the trace
        cfg = with_numeric(dataclasses.replace(run.config, **static), hparams)
        act = run.make_policy(cfg, run.env, run.env_params)
        train = _train_carry(carry)
        key = jax.random.fold_in(jax.random.key(seed), run_index)
        greedy = lambda obs, _key: act(train, obs, None)  # noqa: E731
        return evaluate(greedy, run.env, run.env_params, key, episodes, max_steps).returns

    returns = jax.jit(jax.vmap(one))(carry, numeric, np.asarray(runs, np.int32))
    return np.asarray(returns, np.float64)


def evaluate_run(
    run_dir: str | Path,
    episodes: int = 100,
    checkpoint: int | None = None,
    seed: int = 0,
    max_steps: int = 1000,
    out: str | Path | None = None,
) -> dict[str, Any]:
    """Evaluate every run's greedy policy; writes and returns the ``eval.json`` record."""
    check_positive_int("--episodes", episodes)
    check_positive_int("--max-steps", max_steps)
    run = TrainedRun.open(run_dir)
    plan = run.seg.plan
    per_run = np.full(plan.total, np.nan)
    for c in run.chunks(checkpoint):
        carry, runs = run.load_chunk(c, checkpoint)
        per_run[runs] = _evaluate_chunk(run, carry, runs, episodes, seed, max_steps).mean(1)
    runs = np.flatnonzero(~np.isnan(per_run))
    columns = tidy_metrics(plan.grid, plan.num_seeds, {"eval": per_run[runs][:, None]}, runs=runs)
    try:  # the training run's divergence flags, where there are metrics
        table = run.rd.read_metrics()
        bad = diverged_runs(table) if "diverged" in table else None
    except ValueError:
        bad = None
    if bad is not None:
        columns["diverged"] = bad[columns["config"], columns["seed"]]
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
        ],
        "grid": {k: list(v) for k, v in plan.grid.items()},
    }
    write_json(Path(out) if out is not None else run.rd.eval_json, result)
    return result


def format_eval(result: dict[str, Any]) -> str:
    """The ``eval.json`` record as ``jaxrl eval`` prints it: a line, then the table."""
    table = format_summary(result["configs"], tuple(result["grid"]), "eval return")
    return (
        f"{result['run_dir']}: {result['source']}, greedy policy, {result['episodes']} episodes "
        f"per run\n{table}"
    )


def load_policy(run_dir: str | Path, run: int = 0, checkpoint: int | None = None):
    """``policy(obs, key=None) -> action`` of run ``run`` (flat index: ``config * num_seeds +
    seed``) of a run directory: its final parameters (or checkpoint step ``checkpoint``);
    greedy when ``key`` is None, the learner's exploring policy with a key. Jitted."""
    r = TrainedRun.open(run_dir)
    plan = r.seg.plan
    if not 0 <= run < plan.total:
        raise ValueError(f"run must be in [0, {plan.total}), got {run}")
    chunk = next(c for c in range(plan.num_chunks) if run in set(plan.chunk_runs(c).tolist()))
    if checkpoint is not None and r.chunks(checkpoint) != [chunk]:
        raise ValueError(f"Checkpoint {checkpoint} does not hold run {run}")
    carry, runs = r.load_chunk(chunk, checkpoint)
    i = int(np.flatnonzero(runs == run)[0])
    static, numeric = r.point_values(np.asarray([run]))
    values = {k: float(v[0]) for k, v in numeric.items()}
    act = r.make_policy(dataclasses.replace(r.config, **static, **values), r.env, r.env_params)
    train = _train_carry(jax.tree.map(lambda x: x[i], carry))

    @jax.jit
    def policy(obs, key=None):
        return act(train, obs, key)

    return policy


__all__ = ["TrainedRun", "evaluate_run", "format_eval", "load_policy"]
