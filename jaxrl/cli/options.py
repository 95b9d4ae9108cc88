"""The run options of ``jaxrl train`` / ``sweep`` / ``bench`` and the parsed request.

:class:`RunOptions` is the tyro-built part of the command line that is not the algorithm's
config; :data:`SPEC_OPTIONS` names those of its fields that belong to the run's
:class:`~jaxrl.workflow.runs.RunSpec` (``config.yaml``); :func:`check_options` validates the
rest before anything is built. :class:`TrainRequest` is what :func:`jaxrl.cli.args.parse_train`
returns.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Any

import tyro

from jaxrl.workflow.spec import RunSpec

Append = tyro.conf.UseAppendAction


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """Run options. Values come from the algorithm's defaults, then --config FILE, then flags
    (--resume RUN_DIR takes them from RUN_DIR/config.yaml). --progress-interval N makes the
    program itself report every N updates; 0 reports between segments only, which keeps the
    program in the persistent compilation cache (JAX never caches programs with host
    callbacks); None means 0, or 1/100 of the run with --fused."""

    algo: str = ""  # learner: a name of `jaxrl list`, or a learner module (mypkg.learner)
    env: str = ""  # environment: a name of `jaxrl list`, or a factory (mypkg.envs:make_env)
    env_kwargs: Annotated[tuple[str, ...], Append] = ()  # KEY=VALUE for envs.make (YAML values)
    config: Path | None = None  # YAML/TOML run file, e.g. RUN_DIR/config.yaml; flags override it
    num_seeds: int = 1  # seeds per configuration
    seed: int = 0  # base seed: run k uses fold_in(key(seed), k) at every grid point
    grid: Annotated[tuple[str, ...], Append] = ()  # FIELD=V1,V2,... (tuples: 64x64,32x32)
    run_dir: Path | None = None  # output directory (None: runs/ALGO-ENV-TIME)
    resume: Path | None = None  # continue the run in this directory from its last checkpoint
    overwrite: bool = False  # replace an existing run directory (only files jaxrl wrote)
    segment_updates: int | None = None  # updates per jitted call (None: about 1/20 of the run)
    fused: bool = False  # one call per chunk: fastest, no checkpoints inside a chunk
    chunk_size: int | None = None  # runs per call (None: as many as fit the device memory)
    progress: bool = True  # progress bar / log lines on stderr
    progress_interval: int | None = None  # report from the program every N updates (see above)
    tensorboard: bool = False  # also write TensorBoard scalars (needs tensorboardX)
    compile_cache: bool = True  # persistent compilation cache ($JAXRL_CACHE_DIR, ~/.cache/jaxrl)
    checkpoint_every: int = 1  # checkpoint every N segments
    keep_checkpoints: int = 3  # keep the last N checkpoints
    save_final: bool = True  # save each chunk's final carry (trained parameters) in RUN_DIR/final
    plots: bool = True  # draw learning curves and aggregate bars at the end
    stop_after: int | None = None  # stop after N segments (fused: chunks), checkpointed
    eval_every: int = 0  # evaluate the greedy policy every N updates, in the program (0: off)
    eval_episodes: int = 10  # episodes per evaluation (with --eval-every)
    allow_divergence: bool = False  # exit 0 even when runs diverged (they stay excluded)
    force: bool = False  # start even when the disk estimate exceeds the free space
    coordinator_address: str | None = None  # multi-host: HOST:PORT of process 0
    num_processes: int | None = None  # multi-host: number of processes
    process_id: int | None = None  # multi-host: this process's index
    multihost_timeout: int = 600  # multi-host: seconds to wait for peers (> longest segment)


# RunOptions fields that are part of the RunSpec (config.yaml) rather than runtime choices.
SPEC_OPTIONS = (
    "algo",
    "env",
    "num_seeds",
    "seed",
    "segment_updates",
    "fused",
    "chunk_size",
    "eval_every",
    "eval_episodes",
)


@dataclasses.dataclass(frozen=True)
class TrainRequest:
    spec: RunSpec
    config: Any  # the algorithm's config instance
    options: RunOptions
    run_dir: Path
    resume: bool
    extra: Any = None  # the command's own options (e.g. `jaxrl bench --repeats`)


def check_options(opts: RunOptions) -> None:
    """Range checks of the run options (``ValueError`` naming the flag)."""
    from jaxrl.config import check_positive_int

    check_positive_int("--num-seeds", opts.num_seeds)
    check_positive_int("--seed", opts.seed, allow_zero=True)
    check_positive_int("--checkpoint-every", opts.checkpoint_every)
    check_positive_int("--keep-checkpoints", opts.keep_checkpoints)
    for name in ("segment_updates", "chunk_size"):
        if getattr(opts, name) is not None:
            check_positive_int(f"--{name.replace('_', '-')}", getattr(opts, name))
    if opts.stop_after is not None:
        check_positive_int("--stop-after", opts.stop_after)
    if opts.progress_interval is not None:
        check_positive_int("--progress-interval", opts.progress_interval, allow_zero=True)
    check_positive_int("--eval-every", opts.eval_every, allow_zero=True)
    if opts.eval_every:
        check_positive_int("--eval-episodes", opts.eval_episodes)
    if opts.fused and opts.segment_updates is not None:
        raise ValueError("--fused runs each chunk in one call; drop --segment-updates")


__all__ = ["SPEC_OPTIONS", "Append", "RunOptions", "TrainRequest", "check_options"]
