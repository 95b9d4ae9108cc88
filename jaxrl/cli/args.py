"""Parsing of ``jaxrl train`` / ``sweep`` / ``bench``: run options plus the algorithm's config.

Values come, lowest precedence first, from the config dataclass's defaults, a YAML/TOML run
file (``--config FILE``, or ``RUN_DIR/config.yaml`` with ``--resume RUN_DIR``), then the
command line. tyro builds the parser from :class:`RunOptions` and the algorithm's frozen
config class (help text from their field comments/docstrings); the config's own
``__post_init__`` checks reject invalid values with the field's name.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib
import re
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro
import yaml

from jaxrl.algorithms import Algorithm, algorithm_names, get_algorithm
from jaxrl.workflow.runs import RunDir, RunSpec, diff_specs, load_config_file, plain
from jaxrl.workflow.sweep import validate_grid

Append = tyro.conf.UseAppendAction


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """Run options. Values come from the algorithm's defaults, then --config FILE, then flags
    (--resume RUN_DIR takes them from RUN_DIR/config.yaml). --progress-interval N makes the
    program itself report every N updates; 0 reports between segments only, which keeps the
    program in the persistent compilation cache (JAX never caches programs with host
    callbacks); None means 0, or 1/100 of the run with --fused."""

    algo: str = ""  # learner: tabular, reinforce, a2c, ppo, dqn, ddpg, td3, sac (`jaxrl list`)
    env: str = ""  # environment name (`jaxrl list`)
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
    "algo", "env", "num_seeds", "seed", "segment_updates", "fused", "chunk_size", "eval_every",
    "eval_episodes",
)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class TrainRequest:
    spec: RunSpec
    config: Any  # the algorithm's config instance
    options: RunOptions
    run_dir: Path
    resume: bool
    extra: Any = None  # the command's own options (e.g. `jaxrl bench --repeats`)


# -- values from files and flags ---------------------------------------------------------


def _integral(token: str, default: Any) -> Any:
    """``token`` as an int when it is an integral number such as ``1e6``, else ``default``."""
    try:
        value = float(token)
    except ValueError:
        return default
    return int(value) if value.is_integer() and abs(value) < 2**63 else default


def _is_int_hint(hint: Any) -> bool:
    if typing.get_origin(hint) is Annotated:
        return _is_int_hint(typing.get_args(hint)[0])
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return len(args) == 1 and _is_int_hint(args[0])
    return hint is int


def integral_flags(argv: Sequence[str], int_fields: set[str]) -> list[str]:
    """Rewrite ``--FIELD 1e6`` / ``--FIELD=1e6`` of int fields to ``1000000`` (tyro takes
    ints in Python's syntax only)."""
    out, argv = [], list(argv)
    for i, arg in enumerate(argv):
        prev = argv[i - 1] if i else ""
        if arg.startswith("--") and "=" in arg:
            flag, _, value = arg.partition("=")
            if _flag_field(flag) in int_fields:
                arg = f"{flag}={_integral(value, value)}"
        elif prev.startswith("--") and "=" not in prev and _flag_field(prev) in int_fields:
            arg = str(_integral(arg, arg))
        out.append(arg)
    return out


def _flag_field(flag: str) -> str:
    return flag[2:].rsplit(".", 1)[-1].replace("-", "_")


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def coerce(name: str, value: Any, hint: Any) -> Any:
    """Check a value read from a file against a field's type hint; lists become tuples."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Annotated:
        return coerce(name, value, args[0])
    if hint is Any or hint is object or isinstance(hint, typing.TypeVar):
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return coerce(name, value, arg)
            except ValueError:
                pass
        raise ValueError(f"{name} must be {_type_name(hint)}, got {value!r}")
    if origin is Literal:
        if value not in args:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, str):  # PyYAML reads 1e6 (no dot) as a string
            value = _integral(value, value)
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name} must be an int, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, str):  # PyYAML reads 1e-3 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{name} must be a string, got {value!r}")
        return value
    if origin in (tuple, list, Sequence):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{name} must be a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ValueError(f"{name} must have {len(args)} entries, got {value!r}")
            return tuple(
                coerce(f"{name}[{i}]", v, a)
                for i, (v, a) in enumerate(zip(value, args, strict=True))
            )
        item = args[0] if args else Any
        out = [coerce(f"{name}[{i}]", v, item) for i, v in enumerate(value)]
        return tuple(out) if origin is not list else out
    return value


def config_fields(config_cls: type) -> dict[str, Any]:
    """``{field: type hint}`` of the settable fields of a config dataclass."""
    hints = typing.get_type_hints(config_cls, include_extras=True)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(config_cls) if f.init}


def config_from_dict(config_cls: type, values: Mapping[str, Any], source: str) -> Any:
    """Build ``config_cls`` from file values; unknown fields and wrong types name the field."""
    fields = config_fields(config_cls)
    unknown = [k for k in values if k not in fields]
    if unknown:
        import difflib

        hints = [difflib.get_close_matches(k, fields, n=1) for k in unknown]
        near = "".join(f" (did you mean {h[0]!r}?)" for h in hints if h)
        raise ValueError(
            f"{source}: unknown {config_cls.__name__} field(s) {', '.join(map(repr, unknown))}"
            f"{near}; fields: {', '.join(fields)}"
        )
    kwargs = {k: coerce(k, v, fields[k]) for k, v in values.items()}
    try:
        return config_cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def config_to_dict(config: Any) -> dict[str, Any]:
    out = {}
    for name in config_fields(type(config)):
        try:
            out[name] = plain(getattr(config, name))
        except ValueError:
            raise ValueError(
                f"Config field {name} holds {type(getattr(config, name)).__name__}, which a "
                "run config (YAML) cannot store; set it in Python instead"
            ) from None
    return out


def _number(field: str, token: str, integer: bool) -> float | int:
    try:
        value = float(token)
    except ValueError:
        raise ValueError(f"--grid {field}: {token!r} is not a number") from None
    if integer:
        if not value.is_integer():
            raise ValueError(f"--grid {field}: {token!r} is not an integer (the field is an int)")
        return int(value)
    return value


def _grid_value(field: str, token: Any, default: Any) -> Any:
    """One grid value: a number, or for a tuple field ``64x64`` (``x`` between entries;
    ``()`` or an empty token for the empty tuple)."""
    if isinstance(default, tuple):
        if isinstance(token, (list, tuple)):  # from a YAML file
            items = list(token)
        else:
            text = str(token).strip()
            items = [] if text in ("", "()") else text.split("x")
        integer = all(isinstance(v, int) and not isinstance(v, bool) for v in default)
        return tuple(_number(field, str(v).strip(), integer) for v in items)
    integer = isinstance(default, int) and not isinstance(default, bool)
    return _number(field, str(token), integer)


def parse_grid(
    entries: Sequence[str], base: Mapping[str, Any], config: Any
) -> dict[str, tuple[Any, ...]]:
    """``FIELD=V1,V2,...`` entries (replacing ``base``'s values of that field) as
    ``{field: values}``, validated. A field given twice on the command line is an error."""
    raw: dict[str, list[Any]] = {
        k: list(vs) if isinstance(vs, (list, tuple)) else [vs] for k, vs in base.items()
    }
    seen: set[str] = set()
    for entry in entries:
        name, sep, values = entry.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not values.strip() or not name:
            raise ValueError(f"--grid expects FIELD=V1,V2,..., got {entry!r}")
        if name in seen:
            raise ValueError(
                f"--grid {name} is given twice; list all its values once: --grid {name}=V1,V2,..."
            )
        seen.add(name)
        raw[name] = [v.strip() for v in values.split(",") if v.strip()]
    grid = {}
    for name, tokens in raw.items():
        default = getattr(config, name, None)
        grid[name] = tuple(_grid_value(name, t, default) for t in tokens)
        if len(set(grid[name])) != len(grid[name]):
            raise ValueError(f"--grid {name}: repeated value in {list(grid[name])}")
    validate_grid(config, grid)
    return grid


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


def resolve_algorithm(name: str) -> Algorithm:
    """A registered algorithm, or ``package.module``: any module with one ``*Config``
    dataclass and ``make_train(config, env, env_params) -> Trainer`` (your own learner)."""
    if name in algorithm_names() or "." not in name:
        return get_algorithm(name)
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        raise ValueError(f"--algo {name!r}: cannot import it ({exc})") from None
    configs = [
        v
        for k, v in vars(module).items()
        if k.endswith("Config") and dataclasses.is_dataclass(v) and v.__module__ == name
    ]
    if len(configs) != 1 or not callable(getattr(module, "make_train", None)):
        raise ValueError(
            f"--algo {name!r}: a learner module needs exactly one *Config dataclass and "
            "make_train(config, env, env_params)"
        )
    return Algorithm(
        name, configs[0], module.make_train, module, getattr(module, "make_policy", None)
    )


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
    algo = resolve_algorithm(algo_name)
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
        args=integral_flags(argv, {k for k, h in hints.items() if _is_int_hint(h)}),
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
    _check_options(opts)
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


def _check_options(opts: RunOptions) -> None:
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


__all__ = ["RunOptions", "TrainRequest", "coerce", "config_from_dict", "parse_train"]
