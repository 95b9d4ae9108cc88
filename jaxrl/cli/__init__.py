"""The ``jaxrl`` command (also ``python -m jaxrl``): train, sweep, eval, bench, plot, list.

    jaxrl --version   # jaxrl, jax and jaxlib versions, the default backend and its devices
    jaxrl train --algo ppo --env CartPole-v1 --num-seeds 8 --grid learning_rate=1e-3,3e-4
    jaxrl train --resume runs/ppo-CartPole-v1-20250101-120000
    jaxrl plot runs/ppo-CartPole-v1-20250101-120000
    jaxrl eval runs/ppo-CartPole-v1-20250101-120000 --episodes 100
    jaxrl train --config runs/ppo-CartPole-v1-20250101-120000/config.yaml  # the same run again

Exit status: 0 done; 2 bad input (unknown fields, wrong types, invalid values, a locked, foreign
or unwritable run directory, mismatched checkpoints, not enough disk), with a one-line message
naming the problem (``JAXRL_DEBUG=1`` shows the traceback instead); 3 some runs diverged
(``--allow-divergence``: 0); 4 a process of a multi-host run lost its peers; 130 interrupted.
``--version`` and ``list`` exit with 2 when JAX cannot start a backend (after printing its error).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import tyro

USAGE = """usage: jaxrl {train,sweep,eval,bench,plot,list} [OPTIONS]
       jaxrl --version

commands:
  train   train an algorithm on an environment: seeds x a grid of hyperparameters, in
          segments with checkpoints (--resume RUN_DIR continues), into a run directory
  sweep   the same as train (give the grid with --grid FIELD=V1,V2,...)
  eval    evaluate the greedy policy of every run of a run directory (final or checkpointed
          parameters); writes RUN_DIR/eval.json
  bench   time the train workflow (segments, progress, checkpoints) against the fully
          fused jit(vmap(trainer)) program
  plot    learning curves (95% bootstrap bands) and aggregate bars of run directories
  list    the backend and its devices, environments and algorithms

`jaxrl train --help` lists the run options; `jaxrl train --algo NAME --help` adds every
field of that algorithm's config with its default and meaning."""


@dataclasses.dataclass(frozen=True)
class PlotArgs:
    """Learning curves and aggregate bar charts of one or several run directories."""

    run_dirs: Annotated[tuple[Path, ...], tyro.conf.Positional]  # run directories
    out: Path | None = None  # output folder (None: RUN_DIR/plots for one run, ./plots for several)
    metric: str = "episode_return"  # metric to plot
    x: str = "env_steps"  # x axis column
    smooth: int | None = None  # moving-average window over updates (None: 1/50 of the run)


@dataclasses.dataclass(frozen=True)
class BenchArgs:
    """Extra options of `jaxrl bench` (the rest are `jaxrl train`'s)."""

    repeats: int = 3  # timed runs per mode (after compilation)


def platform_line() -> tuple[str, bool]:
    """``("jaxrl 0.1.0 · jax 0.10.2 · jaxlib 0.10.2 · backend cpu · devices: cpu:0 (cpu)",
    True)``: the versions, JAX's default backend and its local devices grouped by kind, and
    whether the backend started (when it did not, the line ends with JAX's error instead)."""
    import jax
    import jaxlib

    from jaxrl import __version__

    line = f"jaxrl {__version__} · jax {jax.__version__} · jaxlib {jaxlib.__version__}"
    try:
        backend, devices = jax.default_backend(), jax.local_devices()
    except Exception as exc:  # e.g. JAX_PLATFORMS=cuda without a usable GPU or CUDA plugin
        return f"{line} · backend unavailable: {type(exc).__name__}: {exc}", False
    kinds: dict[str, list[str]] = {}
    for d in devices:
        kinds.setdefault(d.device_kind, []).append(str(d))
    listed = "; ".join(f"{', '.join(names)} ({kind})" for kind, names in kinds.items())
    return f"{line} · backend {backend} · devices: {listed}", True


def _version() -> int:
    line, ok = platform_line()
    print(line)
    return 0 if ok else 2


def _list() -> int:
    import envs
    from jaxrl.algorithms import algorithm_names, get_algorithm

    line, ok = platform_line()
    print(line)
    if not ok:  # the learners' modules need a backend too
        return 2
    print("environments:")
    for name in envs.registered_names():
        print(f"  {name}")
    print("algorithms:")
    for name in algorithm_names():
        try:
            algo = get_algorithm(name)
            doc = (getattr(algo.module, "__doc__", None) or "").strip().splitlines()
            print(f"  {name:10s} {algo.config_cls.__name__:16s} {doc[0] if doc else ''}")
        except Exception as exc:  # a learner that fails to import is reported, not fatal
            print(f"  {name:10s} (unavailable: {type(exc).__name__}: {exc})")
    return 0


@dataclasses.dataclass(frozen=True)
class EvalArgs:
    """Evaluate the greedy policy of every run of a run directory; writes RUN_DIR/eval.json."""

    run_dir: Annotated[Path, tyro.conf.Positional]  # a run directory of `jaxrl train`
    episodes: int = 100  # episodes per run
    checkpoint: int | None = None  # a checkpoint step instead of the final parameters
    seed: int = 0  # evaluation seed (run k uses fold_in(key(seed), k))
    max_steps: int = 1000  # step limit per episode
    out: Path | None = None  # where to write the JSON (None: RUN_DIR/eval.json)


def _plot(argv: Sequence[str]) -> int:
    args = tyro.cli(PlotArgs, args=list(argv), prog="jaxrl plot")
    from jaxrl.workflow.plotting import plot_runs

    for path in plot_runs(args.run_dirs, args.out, args.metric, args.x, args.smooth):
        print(path)
    return 0


def _train(argv: Sequence[str], command: str) -> int:
    from jaxrl.cli.args import parse_train

    req = parse_train(argv, command)
    from jaxrl.cli.build import setup_jax
    from jaxrl.cli.outputs import divergence_warning
    from jaxrl.cli.train import train

    setup_jax(req.options)
    try:
        summary = train(req)
    except Exception as exc:
        from jaxrl.cli.multihost import exit_if_peer_lost

        exit_if_peer_lost(exc)  # several processes, a peer died: exit status 4
        raise
    warning = divergence_warning(summary)
    if warning is None:
        return 0
    if req.options.allow_divergence:
        print(f"jaxrl {command}: warning: {warning}", file=sys.stderr)
        return 0
    print(
        f"jaxrl {command}: warning: {warning}. Exit status 3 (--allow-divergence: 0)",
        file=sys.stderr,
    )
    return 3


def _eval(argv: Sequence[str]) -> int:
    args = tyro.cli(EvalArgs, args=list(argv), prog="jaxrl eval")
    from jaxrl.workflow.policy import evaluate_run, format_eval

    result = evaluate_run(
        args.run_dir, args.episodes, args.checkpoint, args.seed, args.max_steps, args.out
    )
    print(format_eval(result))
    return 0


def _bench(argv: Sequence[str]) -> int:
    from jaxrl.cli.args import parse_train
    from jaxrl.cli.bench import compare, format_rows
    from jaxrl.cli.build import setup_jax

    req = parse_train(argv, "bench", extra=BenchArgs)
    setup_jax(req.options)
    print(format_rows(compare(req, req.extra.repeats)))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxrl`` command line; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    if argv[0] == "--version":
        return _version()
    command, rest = argv[0], argv[1:]
    commands = {
        "train": lambda: _train(rest, "train"),
        "sweep": lambda: _train(rest, "sweep"),
        "eval": lambda: _eval(rest),
        "bench": lambda: _bench(rest),
        "plot": lambda: _plot(rest),
        "list": _list,
    }
    if command not in commands:
        print(f"jaxrl: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
        return 2
    try:
        return commands[command]()
    except SystemExit as exc:  # tyro's --help and parse errors
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except (ValueError, OSError) as exc:
        if os.environ.get("JAXRL_DEBUG"):
            raise
        print(f"jaxrl {command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxrl {command}: interrupted", file=sys.stderr)
        return 130


__all__ = ["EvalArgs", "PlotArgs", "main", "platform_line"]
