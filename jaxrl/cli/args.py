"""Parsing of ``jaxrl train`` / ``sweep`` / ``bench``: run options plus the algorithm's config.

Values come, lowest precedence first, from the config dataclass's defaults, a YAML/TOML run
file (``--config FILE``, or ``RUN_DIR/config.yaml`` with ``--resume RUN_DIR``), then the
command line. tyro builds the parser from :class:`RunOptions` and the algorithm's frozen
config class (help text from their field comments/docstrings); the config's own
``__post_init__`` checks reject invalid values with the field's name.

The pieces live in :mod:`jaxrl.cli.options` (:class:`RunOptions`, :class:`TrainRequest`),
:mod:`jaxrl.workflow.coercion` (file values against type hints) and :mod:`jaxrl.cli.grid`
(``--grid``). ``--algo`` takes a registered name or a learner module's import path
(:func:`jaxrl.algorithms.get_algorithm`), ``--env`` a registered name or a factory's
``module:attr`` path (:func:`envs.make`).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import re
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any

import tyro
import yaml

from jaxrl.algorithms import algorithm_names, get_algorithm
from jaxrl.cli.grid import parse_grid
from jaxrl.cli.options import SPEC_OPTIONS, RunOptions, TrainRequest, check_options
from jaxrl.workflow.coercion import (
    coerce,
    config_fields,
    config_from_dict,
    config_to_dict,
    integral_flags,
    is_int_hint,
)
from jaxrl.workflow.run_dir import RunDir
from jaxrl.workflow.spec import RunSpec, diff_specs, load_config_file

# -- run-file values and names -------------------------------------------------------------


def parse_env_kwargs(entries: Sequence[str], base: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for entry in entries:
        key, sep, value = entry.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--env-kwargs expects KEY=VALUE, got {entry!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            out[key.strip()] = value
    return out


def default_run_dir(algo: str, env: str) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{algo}-{env}-{stamp}")
    path, i = base, 1
    while path.exists():
        path, i = base.with_name(f"{base.name}-{i}"), i + 1
    return path


# -- the parser --------------------------------------------------------------------------


def _pre_parse(argv: Sequence[str]) -> argparse.Namespace:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--algo")
    pre.add_argument("--config", type=Path)
    pre.add_argument("--resume", type=Path)
    pre.add_argument("--run-dir", "--run_dir", type=Path)
    pre.add_argument("-h", "--help", action="store_true")
    return pre.parse_known_args(list(argv))[0]


def _tyro_parser(config_cls: type | None, algo: str, extra: type | None = None):
    fields = [("run", Annotated[RunOptions, tyro.conf.OmitArgPrefixes], None)]
    if extra is not None:
        fields.append(("extra", Annotated[extra, tyro.conf.OmitArgPrefixes], None))
    if config_cls is not None:
        clash = set(config_fields(config_cls)) & {f.name for f in dataclasses.fields(RunOptions)}
        marker = () if clash else (tyro.conf.OmitArgPrefixes,)
        hint = Annotated[(config_cls, *marker, tyro.conf.arg(name=algo))]
        fields.append(("config", hint, None))
    return dataclasses.make_dataclass("Args", [(n, t) for n, t, _ in fields], frozen=True)


def parse_train(
    argv: Sequence[str], command: str = "train", extra: type | None = None
) -> TrainRequest:
    """Parse ``jaxrl train`` arguments into a validated :class:`TrainRequest`.

    ``--help`` prints the help and exits (``SystemExit(0)``); bad flags exit with tyro's
    message (``SystemExit(2)``); invalid values from files raise ``ValueError``.
    """
    pre = _pre_parse(argv)
    if pre.config is not None and pre.resume is not None:
        raise ValueError("Give either --config FILE or --resume RUN_DIR, not both")
    if pre.resume is not None and pre.run_dir is not None:
        raise ValueError(
            "--resume RUN_DIR continues the run in RUN_DIR; drop --run-dir (or copy the run "
            "directory and resume the copy)"
        )
    file: dict[str, Any] = {}
    source = "command line"
    if pre.resume is not None:
        file, source = RunDir(pre.resume).read_spec(), str(RunDir(pre.resume).config)
    elif pre.config is not None:
        file, source = load_config_file(pre.config), str(pre.config)
    algo_name = pre.algo or file.get("algo") or ""
    prog = f"jaxrl {command}"
    if not algo_name:
        names = ", ".join(algorithm_names())
        if pre.help:
            tyro.cli(
                _tyro_parser(None, "", extra),
                args=["--help"],
                prog=prog,
                description=f"Add --algo NAME to --help to list the algorithm's fields ({names}).",
            )
        raise ValueError(f"--algo is required (one of {names}, or set 'algo:' in --config)")
    algo = get_algorithm(algo_name)
    cfg_default = config_from_dict(algo.config_cls, file.get("config") or {}, source)
    run_default = RunOptions(
        **{k: file[k] for k in SPEC_OPTIONS if file.get(k) is not None},
        **({"resume": pre.resume} if pre.resume is not None else {}),
    )
    for key in SPEC_OPTIONS:
        hint = typing.get_type_hints(RunOptions)[key]
        value = coerce(f"{source}: {key}", getattr(run_default, key), hint)
        run_default = dataclasses.replace(run_default, **{key: value})
    Args = _tyro_parser(algo.config_cls, algo_name, extra)
    defaults = (run_default, extra()) if extra is not None else (run_default,)
    hints = {**config_fields(algo.config_cls), **typing.get_type_hints(RunOptions)}
    args = tyro.cli(
        Args,
        args=integral_flags(argv, {k for k, h in hints.items() if is_int_hint(h)}),
        prog=prog,
        default=Args(*defaults, cfg_default),
        description=f"Train {algo_name} ({algo.config_cls.__name__}); run options, then the "
        "algorithm's fields.",
    )
    opts, config = args.run, args.config
    if opts.algo != algo_name:
        raise ValueError(f"--algo {opts.algo!r} disagrees with {source} (algo: {algo_name!r})")
    if not opts.env:
        raise ValueError("--env is required (see `jaxrl list`)")
    check_options(opts)
    grid = parse_grid(opts.grid, file.get("grid") or {}, config)
    env_kwargs = parse_env_kwargs(opts.env_kwargs, file.get("env_kwargs") or {})
    spec = RunSpec(
        algo=algo_name,
        env=opts.env,
        env_kwargs=env_kwargs,
        num_seeds=opts.num_seeds,
        seed=opts.seed,
        grid=grid,
        segment_updates=None if opts.fused else opts.segment_updates,
        fused=opts.fused,
        chunk_size=opts.chunk_size,
        eval_every=opts.eval_every,
        eval_episodes=opts.eval_episodes if opts.eval_every else 0,
        config=config_to_dict(config),
    )
    if pre.resume is not None:
        stored = {k: file.get(k) for k in spec.to_dict()}
        changed = diff_specs(stored, spec.to_dict())
        if changed:
            raise ValueError(
                f"--resume continues {pre.resume} as configured; these differ from its "
                f"config.yaml: {'; '.join(changed)}"
            )
        run_dir = pre.resume
    else:
        run_dir = opts.run_dir or default_run_dir(algo_name, opts.env)
    extra_args = args.extra if extra is not None else None
    return TrainRequest(spec, config, opts, Path(run_dir), pre.resume is not None, extra_args)


__all__ = [
    "default_run_dir",
    "parse_env_kwargs",
    "parse_train",
]
