"""Checks and figures before anything compiles: writable outputs, the size of a sweep, the
disk it will take (``jaxrl train`` refuses, exit 2, when that exceeds the free space) and the
env steps of its in-program evaluation against training's (a warning when evaluation's are
more)."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from jaxrl.cli.options import RunOptions
from jaxrl.training import Trainer
from jaxrl.workflow.build import EVAL_MAX_STEPS
from jaxrl.workflow.run_dir import LOCK, RunDir
from jaxrl.workflow.spec import RunSpec

# Bytes per (run, update, column) cell of the metrics: CSV text (~12), metrics.npz (8),
# metrics.parquet (~8), the chunk's npz and checkpoint histories (4 each).
CELL_BYTES = 36


def format_bytes(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def existing_ancestor(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_writable(path: Path, what: str) -> None:
    """Raise ``ValueError`` unless a file can be created in ``path`` (or, when it does not
    exist yet, in the nearest existing folder above it, and that folder is a folder)."""
    target = Path(path)
    probe_dir = target if target.exists() else existing_ancestor(target)
    if not probe_dir.is_dir():
        raise ValueError(f"Cannot write {what} {target}: {probe_dir} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=probe_dir, prefix=".jaxrl-probe-"):
            pass
    except OSError as exc:
        raise ValueError(
            f"Cannot write {what} {target}: {probe_dir} is not writable ({exc.strerror or exc})"
        ) from None


def check_run_dir(rd: RunDir, resume: bool, overwrite: bool) -> None:
    """Refuse, before anything is written, what would lose data or fail late: a missing or
    unwritable run directory on resume; an unwritable output; an existing directory without
    ``overwrite``; with it, one that is not a run directory or holds files jaxrl did not write.
    """
    if resume:
        if not rd.path.is_dir():
            raise ValueError(f"--resume {rd.path}: no such run directory")
        for path in (rd.path, rd.checkpoints, rd.chunks, rd.final, rd.plots):
            if path.is_dir():
                check_writable(path, "the run directory" if path == rd.path else "folder")
        return
    check_writable(rd.path, "the run directory")
    contents = [p.name for p in rd.path.iterdir()] if rd.path.is_dir() else []
    if not [name for name in contents if name != LOCK]:
        return
    if not overwrite:
        raise ValueError(
            f"Run directory {rd.path} already exists: continue it with --resume {rd.path}, "
            "replace it with --overwrite, or pick another --run-dir"
        )
    rd.check_replaceable()


@dataclasses.dataclass(frozen=True)
class EvalCost:
    """Env steps of one run's training and of its in-program evaluation, from the config and
    the env's time limit (nothing is compiled).

    Evaluation: ``evaluations x episodes x episode_steps``, with ``episode_steps`` the env's
    time limit capped at :data:`EVAL_MAX_STEPS`: an upper bound, as episodes that terminate
    early stop early. Training: ``num_updates x`` the env steps of one update (``None``: the
    learner's config does not say; ``train_bound``: an upper bound, as for tabular episodes).
    """

    eval_every: int
    episodes: int  # per evaluation
    episode_steps: int  # upper bound of one evaluation episode
    num_updates: int
    train_steps: int | None
    train_bound: bool = False

    @property
    def evaluations(self) -> int:
        """Every ``eval_every`` updates and after the last."""
        return -(-self.num_updates // self.eval_every)

    @property
    def eval_steps(self) -> int:
        return self.evaluations * self.episodes * self.episode_steps

    @property
    def ratio(self) -> float:
        """Evaluation's env steps over training's (``nan``: training's unknown)."""
        return self.eval_steps / self.train_steps if self.train_steps else math.nan

    @property
    def share(self) -> float:
        """Evaluation's share of all env steps of a run (``nan``: training's unknown)."""
        return self.ratio / (1 + self.ratio)

    def describe(self) -> str:
        where = (
            f"{self.evaluations:,} evaluations x {self.episodes:,} episodes x up to "
            f"{self.episode_steps:,} steps"
        )
        if self.train_steps is None:
            return f"evaluation up to {self.eval_steps:,} ({where})"
        bound = "up to " if self.train_bound else ""
        return (
            f"training {bound}{self.train_steps:,}, evaluation up to {self.eval_steps:,} "
            f"({where}; {self.share:.0%} of all)"
        )

    def warning(self) -> str | None:
        """One line when evaluation may take more env steps than training, else ``None``."""
        if self.train_steps is None or self.eval_steps <= self.train_steps:
            return None
        per_eval = self.episodes * self.episode_steps
        fits = self.train_steps // per_eval  # evaluations that fit in training's env steps
        remedy = (
            f"--eval-every {-(-self.num_updates // fits):,} or more keeps evaluation within "
            "training's env steps"
            if fits
            else "one evaluation alone takes more env steps than training: lower --eval-episodes"
        )
        return (
            f"evaluation may take up to {_ratio(self.ratio)}x the env steps of training "
            f"({self.eval_steps:,} vs {self.train_steps:,} per run): ~{self.share:.0%} of the "
            "run's time if an evaluation step costs what a training step does (estimated from "
            f"env steps alone); {remedy} (docs/workflow.md, Evaluation)"
        )


def _ratio(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The size of a run, computed from shapes and configs only (nothing is compiled)."""

    num_points: int
    num_seeds: int
    num_groups: int
    num_updates: int  # the largest group's
    carry_bytes: int  # per run, the largest group's
    checkpoint_bytes: int
    final_bytes: int
    metrics_bytes: int
    evaluation: EvalCost | None = None  # the group where evaluation weighs most

    @property
    def runs(self) -> int:
        return self.num_points * self.num_seeds

    @property
    def disk_bytes(self) -> int:
        return self.checkpoint_bytes + self.final_bytes + self.metrics_bytes

    def describe(self) -> str:
        groups = f", {self.num_groups} structural groups" if self.num_groups > 1 else ""
        steps = ""
        if self.evaluation:
            which = " (the group where evaluation weighs most)" if self.num_groups > 1 else ""
            steps = f"; env steps per run{which}: {self.evaluation.describe()}"
        return (
            f"{self.runs:,} runs ({self.num_points:,} configs x {self.num_seeds:,} seeds{groups}),"
            f" up to {self.num_updates:,} updates each{steps}; disk "
            f"~{format_bytes(self.disk_bytes)} (checkpoints {format_bytes(self.checkpoint_bytes)}"
            f", final carries {format_bytes(self.final_bytes)}, metrics "
            f"{format_bytes(self.metrics_bytes)})"
        )

    def warning(self) -> str | None:
        """The evaluation warning (:meth:`EvalCost.warning`), if any."""
        return self.evaluation.warning() if self.evaluation else None


def episode_limit(env_params: Any) -> int | None:
    """The time limit an env's params state: ``max_steps_in_episode`` (classic control,
    tabular, gymnax) or ``max_steps`` (MJX); ``None`` when they name none."""
    for name in ("max_steps_in_episode", "max_steps"):
        value = getattr(env_params, name, None)
        if value is not None and np.ndim(value) == 0:
            return int(value)
    return None


def update_env_steps(config: Any, time_limit: int | None) -> tuple[int | None, bool]:
    """``(env steps of one update of config's learner, whether that is an upper bound)``: its
    ``steps_per_update`` (on- and off-policy learners, tabular step mode); REINFORCE's
    ``num_envs x rollout_length``; a tabular episode's ``max_episode_steps`` or the env's
    time limit if lower (a bound); ``None`` for a config that states none of these."""
    from jaxrl.agents.reinforce import ReinforceConfig
    from jaxrl.tabular import TabularConfig

    if isinstance(config, TabularConfig) and config.budget_steps is None:
        return min(config.max_episode_steps, time_limit or config.max_episode_steps), True
    if isinstance(config, ReinforceConfig):
        return config.num_envs * config.rollout_length, False
    steps = getattr(config, "steps_per_update", None)
    return (steps if isinstance(steps, int) else None), False


def eval_cost(
    config: Any, num_updates: int, eval_every: int, eval_episodes: int, time_limit: int | None
) -> EvalCost:
    """:class:`EvalCost` of one run of ``config`` (``num_updates`` updates) evaluated every
    ``eval_every`` updates on ``eval_episodes`` episodes of an env with ``time_limit``."""
    per_update, bound = update_env_steps(config, time_limit)
    return EvalCost(
        eval_every,
        eval_episodes,
        min(time_limit or EVAL_MAX_STEPS, EVAL_MAX_STEPS),
        num_updates,
        None if per_update is None else num_updates * per_update,
        bound,
    )


def _tree_bytes(tree: Any) -> int:
    """Bytes of a tree of shapes as stored (typed keys as their key data)."""
    import jax

    from jaxrl.workflow.checkpoint import to_storable

    tree = jax.eval_shape(to_storable, tree)
    return sum(math.prod(x.shape) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree))


def estimate_run(
    make_trainer: Callable[[Any], Trainer],
    base_config: Any,
    grid: dict,
    opts: RunOptions,
    spec: RunSpec,
) -> Estimate:
    """Carry and metric shapes of one run per structural group (``jax.eval_shape``), scaled
    to the sweep: ``keep_checkpoints + 1`` checkpoints of the largest chunk (orbax keeps
    the old ones until a new one is complete), every run's final carry, and the metrics.
    With ``spec.eval_every``, the :class:`EvalCost` of the group where evaluation weighs most
    against training."""
    import jax

    import envs
    from jaxrl.workflow.sweep import normalize_grid, points, structural_fields

    grid = normalize_grid(base_config, grid)
    structural = structural_fields(base_config, grid)
    groups = points({n: grid[n] for n in structural})
    num_points = math.prod(len(v) for v in grid.values())
    per_group = num_points // max(1, len(groups))
    time_limit = (
        episode_limit(envs.make(spec.env, **spec.env_kwargs)[1]) if spec.eval_every else None
    )
    carry_bytes, num_updates, columns, costs = 0, 0, 0, []
    for static in groups:
        config = dataclasses.replace(base_config, **static)
        trainer = make_trainer(config)
        carry = jax.eval_shape(trainer.init, jax.random.key(0))
        _, metrics = jax.eval_shape(trainer.update, carry)
        carry_bytes = max(carry_bytes, _tree_bytes(carry))
        num_updates = max(num_updates, trainer.num_updates)
        columns = max(columns, len(metrics) + len(grid) + 4)
        if spec.eval_every:
            every, episodes = spec.eval_every, spec.eval_episodes
            costs.append(eval_cost(config, trainer.num_updates, every, episodes, time_limit))
    runs = num_points * spec.num_seeds
    chunk = min(spec.chunk_size or per_group * spec.num_seeds, per_group * spec.num_seeds)
    checkpoints = 0
    if not spec.fused:
        history = chunk * num_updates * columns * 4
        checkpoints = (opts.keep_checkpoints + 1) * (chunk * carry_bytes + history)
    final = runs * carry_bytes if opts.save_final else 0
    metrics = runs * num_updates * columns * CELL_BYTES
    return Estimate(
        num_points,
        spec.num_seeds,
        len(groups),
        num_updates,
        carry_bytes,
        checkpoints,
        final,
        metrics,
        max(costs, key=_weight, default=None),
    )


def _weight(cost: EvalCost) -> float:
    """How much evaluation weighs: its ratio to training, or its env steps when training's
    are unknown (as they are for every group of the learner then)."""
    return cost.ratio if cost.train_steps else cost.eval_steps


def folder_bytes(path: Path) -> int:
    total = 0
    for root, _, files in os.walk(path):
        for name in files:
            with contextlib.suppress(OSError):
                total += os.lstat(os.path.join(root, name)).st_size
    return total


def check_disk(estimate: Estimate, run_dir: Path, force: bool) -> tuple[int, int]:
    """``(bytes still needed, free bytes)``; ``ValueError`` with the figures when they do not
    fit, unless ``force``."""
    have = folder_bytes(run_dir) if run_dir.is_dir() else 0
    need = max(0, estimate.disk_bytes - have)
    free = shutil.disk_usage(existing_ancestor(run_dir)).free
    if need > free and not force:
        raise ValueError(
            f"This run needs about {format_bytes(need)} of disk and {existing_ancestor(run_dir)} "
            f"has {format_bytes(free)} free: {estimate.describe()}. Use fewer seeds or grid "
            "points, --keep-checkpoints 1, --no-save-final, or --force to start anyway"
        )
    return need, free


__all__ = [
    "EVAL_MAX_STEPS",
    "Estimate",
    "EvalCost",
    "check_disk",
    "check_run_dir",
    "check_writable",
    "episode_limit",
    "estimate_run",
    "eval_cost",
    "format_bytes",
    "update_env_steps",
]
