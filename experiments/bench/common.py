"""Shared pieces of the benchmark sections: device slug, timing, targets, section command line.

A *section* is a module ``experiments.bench.<module>`` with a ``run(args) -> dict`` function
(``args``: :class:`SectionArgs`) and ``if __name__ == "__main__": section_main(NAME, run)``.
:func:`section_main` gives it the command line ``--out DIR [--quick]`` and writes
``DIR/<NAME>.json``: the dict ``run`` returned plus :func:`meta` (the device, the JAX
version, the date, the command line that ran and, when the GPU report launched the section,
the report's own command line) and the elapsed time. A key of ``run``'s dict that
:func:`meta` writes too is an error: a section cannot hide its provenance. ``run`` may raise
:class:`Skip` (a peer library or a learner is missing): ``DIR/<NAME>.skipped.json`` records
why and no ``<NAME>.json`` is written, so a later run tries the section again.

A *resumable* section writes its rows so far after every row (:func:`write_partial`,
``complete: false``), so that a run stopped early keeps them, and resumes them on its next
run (:func:`resume`): when that file is unfinished, of the same ``--quick`` setting and
every row has this run's sizes, its rows are kept and only the missing ones run. Its JSON
then records how many runs its rows come from (``calls``, :func:`calls_so_far`);
``elapsed_s`` is always the last run's time.
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib.util
import json
import os
import re
import shlex
import statistics
import sys
import time
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any

from experiments import cli

# Compile fast on CPU for quick (smoke) runs: the numbers then mean nothing anyway. (LLVM code
# generation in one piece: splitting a small program for parallel codegen costs more CPU time,
# measured 15-25% of the compile time of a PPO program and of the DP solvers, same results.)
# CPU-only flags: a CUDA jaxlib aborts at start-up on them, so they go into XLA_FLAGS only for
# a process whose backend is the CPU (:func:`quick_xla_flags`).
QUICK_XLA_FLAGS = (
    "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true "
    "--xla_cpu_use_fusion_emitters=false --xla_cpu_parallel_codegen_split_count=1"
)


REPORT_COMMAND_ENV = "JAXRL_BENCH_REPORT_COMMAND"  # set by the GPU report for its sections
DEADLINE_ENV = "JAXRL_BENCH_DEADLINE"  # Unix seconds a section must finish by (GPU report)


def quick_xla_flags(platforms: str | None) -> str:
    """:data:`QUICK_XLA_FLAGS` for a process whose ``JAX_PLATFORMS`` is ``platforms`` when
    that selects the CPU alone, else ``""`` (GPU/TPU XLA rejects the CPU-only flags)."""
    return QUICK_XLA_FLAGS if (platforms or "").strip().lower() == "cpu" else ""


def portable(arg: str) -> str:
    """``arg`` with an absolute path inside the current directory made relative to it (also
    in ``--flag=PATH``), so that a recorded command names no folder of the producing machine."""
    flag, eq, value = arg.rpartition("=") if arg.startswith("-") else ("", "", arg)
    here = Path.cwd().resolve()
    if os.path.isabs(value) and Path(value).resolve().is_relative_to(here):
        value = str(Path(value).resolve().relative_to(here))  # else: kept as given
    return flag + eq + value


def command_line(argv: list[str] | None = None, module: str | None = None) -> str:
    """The command line that is running, as typed: ``python -m MODULE ARGS`` (``MODULE``: the
    ``__main__`` module's unless given; ``ARGS``: ``argv``, default ``sys.argv[1:]``), paths
    made :func:`portable`; the interpreter is written ``python`` (its path is the machine's)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    module = module or (spec.name if spec is not None else None)
    head = ["-m", module] if module else [portable(sys.argv[0])]
    args = sys.argv[1:] if argv is None else list(argv)
    return shlex.join(["python", *head, *map(portable, args)])


class Skip(Exception):
    """Raised by a section that cannot run here (missing peer library or learner)."""


@dataclasses.dataclass(frozen=True)
class SectionArgs:
    out: Path  # folder of this device's JSON (benchmarks/<device-slug>)
    quick: bool  # tiny sizes (CPU smoke run)


def slugify(text: str) -> str:
    """``"NVIDIA H100 80GB HBM3"`` -> ``"nvidia-h100-80gb-hbm3"``."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "unknown"


def device_kind() -> str:
    import jax

    return jax.devices()[0].device_kind


def device_slug() -> str:
    return slugify(device_kind())


def have(module: str) -> bool:
    """Whether ``module`` can be imported (without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require(module: str, what: str | None = None) -> None:
    """Raise :class:`Skip` ("no <module>") unless ``module`` is importable."""
    if not have(module):
        raise Skip(f"no {what or module}")


def import_rejax():
    """Import rejax (a peer). gymnax 0.0.9 imports seaborn only to colour Pong frames: a
    placeholder module stands in when seaborn is absent (no plotting is done here)."""
    require("rejax")
    if not have("seaborn"):
        import types

        sys.modules.setdefault("seaborn", types.ModuleType("seaborn"))
    import rejax

    return rejax


def enable_compile_cache(path: str | Path) -> None:
    """JAX's persistent compilation cache in ``path``, for every program (no size floor)."""
    import jax

    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def read_json(path: str | Path) -> Any:
    return json.loads(Path(path).read_text())


def read_previous(path: str | Path) -> Any:
    """The JSON at ``path`` (a section's earlier result), or None when missing or unreadable."""
    try:
        return read_json(path)
    except (OSError, ValueError):
        return None


def resumable(previous: Any, quick: bool, matches: Callable[[dict], bool], **fields: Any) -> bool:
    """Whether ``previous`` is an unfinished run that this run continues: a dict with
    ``complete: false``, this run's ``quick``, the top-level ``fields`` given, and a list of
    ``rows`` that all pass ``matches(row)`` (the section's check that a row has this run's
    sizes)."""
    rows = previous.get("rows") if isinstance(previous, dict) else None
    return (
        isinstance(rows, list)
        and previous.get("complete") is False
        and previous.get("quick") == quick
        and all(previous.get(k) == v for k, v in fields.items())
        and all(isinstance(r, dict) and matches(r) for r in rows)
    )


def split_done(
    rows: list[dict], planned: list[Hashable], key: Callable[[dict], Hashable]
) -> tuple[list[dict], list[Hashable]]:
    """``(kept, missing)``: the first row of each planned key (in the order of ``planned``)
    and the planned keys without a row. Rows of keys not planned are dropped."""
    done: dict[Hashable, dict] = {}
    for r in rows:
        done.setdefault(key(r), r)
    return [done[k] for k in planned if k in done], [k for k in planned if k not in done]


def resume(
    previous: Any,
    quick: bool,
    matches: Callable[[dict], bool],
    key: Callable[[dict], Hashable],
    planned: list[Hashable],
    **fields: Any,
) -> tuple[list[dict], list[Hashable]]:
    """``(rows kept, keys left to run)`` of a run that plans the rows ``planned`` (their
    ``key(row)``): :func:`split_done` of the rows of ``previous`` when it is
    :func:`resumable`, else ``([], planned)`` (a fresh run)."""
    rows = previous["rows"] if resumable(previous, quick, matches, **fields) else []
    return split_done(rows, planned, key)


def calls_so_far(previous: Any, resumed: bool) -> int:
    """How many calls of a section the rows of its JSON come from, this one included: 1 for a
    fresh run; for a resumed one, one more than the earlier file's ``calls`` (a file written
    before calls were counted holds one call's rows). A section records it as ``calls``, since
    ``elapsed_s`` is the time of the last call only (each call's time is in ``report.json``)."""
    if not resumed:
        return 1
    n = previous.get("calls") if isinstance(previous, dict) else None
    return (n if isinstance(n, int) and n >= 1 else 1) + 1


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall seconds of ``jax.block_until_ready(fn())`` over ``repeats`` calls."""
    import jax

    times, out = [], None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def compile_timed(fn: Callable, *args: Any) -> tuple[Any, float]:
    """``(jax.jit(fn).lower(*args).compile(), seconds)``."""
    import jax

    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - t0


def target(
    label: str,
    goal: str,
    value: float | None,
    met: bool | None,
    *,
    seeds: int | None = None,
    seeds_asked: int | None = None,
    budget: int | None = None,
    budget_asked: int | None = None,
    **extra: Any,
) -> dict:
    """One target: ``status`` is met / missed, pending (no value), or *inconclusive* when the
    measurement rests on fewer seeds than ``seeds_asked`` or fewer env steps than
    ``budget_asked`` (then ``observed`` keeps what it would have been: met / missed)."""
    status = "pending" if value is None or met is None else ("met" if met else "missed")
    evidence = {"seeds": seeds, "seeds_asked": seeds_asked, "budget": budget,
                "budget_asked": budget_asked}  # fmt: skip
    evidence = {k: v for k, v in evidence.items() if v is not None}
    short = (seeds_asked is not None and (seeds or 0) < seeds_asked) or (
        budget_asked is not None and (budget or 0) < budget_asked
    )
    if status != "pending" and short:
        evidence["observed"], status = status, "inconclusive"
    return {"label": label, "goal": goal, "value": value, "status": status, **evidence, **extra}


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON atomically (a partial file is never left behind)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=_json_default, allow_nan=True))
    os.replace(tmp, path)


def _json_default(x: Any) -> Any:
    try:
        import numpy as np

        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(x, Path):
        return str(x)
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    return str(x)


def meta(
    name: str, quick: bool, elapsed_s: float | None, argv: list[str] | None = None
) -> dict[str, Any]:
    """Provenance of a section's JSON: device, JAX version, date, the command line of this
    process (:func:`command_line` of ``argv``) and the GPU report's that launched it (None
    when the section ran alone)."""
    import jax

    return {
        "section": name,
        "device": device_kind(),
        "device_slug": device_slug(),
        "backend": jax.default_backend(),
        "device_count": jax.device_count(),
        "jax": jax.__version__,
        "python": sys.version.split()[0],
        "quick": quick,
        "command": command_line(argv),
        "report_command": os.environ.get(REPORT_COMMAND_ENV),
        "elapsed_s": elapsed_s,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def with_meta(
    name: str, quick: bool, elapsed_s: float | None, result: dict, argv: list[str] | None = None
) -> dict:
    """``meta(...)`` followed by ``result``; a key of ``result`` that :func:`meta` writes too
    raises ``ValueError`` (it would hide the device, JAX version or command)."""
    head = meta(name, quick, elapsed_s, argv)
    clash = sorted(set(head) & set(result))
    if clash:
        raise ValueError(f"section {name}: its result must not set {clash} (written by meta)")
    return {**head, **result}


def write_partial(args: SectionArgs, name: str, result: dict) -> None:
    """Write what a section has measured so far as ``DIR/<name>.json`` with ``complete:
    false``: a section stopped before its end keeps its finished rows (the report reruns an
    incomplete section on its next run; the tables show the rows with the device named)."""
    write_json(args.out / f"{name}.json", {**with_meta(name, args.quick, None, result),
                                           "complete": False})  # fmt: skip


def section_main(name: str, run: Callable[[SectionArgs], dict], argv: list[str] | None = None):
    """Command line of a section: ``--out DIR [--quick]``; writes ``DIR/<name>.json``."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)  # run as ``python -m``
    module = spec.name if spec is not None else None
    doc = sys.modules["__main__"].__doc__ if module else f"benchmark section {name}"
    p = cli.parser(doc, module, out=cli.REQUIRED, quick="tiny sizes (CPU smoke run)")
    a = p.parse_args(argv)
    import jax

    jax.config.update("jax_default_matmul_precision", "highest")
    args = SectionArgs(out=a.out, quick=a.quick)
    t0 = time.perf_counter()
    try:
        result = run(args)
    except Skip as e:
        skipped = with_meta(name, a.quick, 0.0, {"skipped": str(e)}, argv)
        write_json(a.out / f"{name}.skipped.json", skipped)
        print(f"[{name}] skipped: {e}", flush=True)
        return None
    result = with_meta(name, a.quick, time.perf_counter() - t0, result, argv)
    write_json(a.out / f"{name}.json", result)
    print(f"[{name}] wrote {a.out / f'{name}.json'}", flush=True)
    return result


__all__ = [
    "DEADLINE_ENV",
    "QUICK_XLA_FLAGS",
    "REPORT_COMMAND_ENV",
    "SectionArgs",
    "Skip",
    "calls_so_far",
    "command_line",
    "compile_timed",
    "enable_compile_cache",
    "device_kind",
    "device_slug",
    "have",
    "import_rejax",
    "median_time",
    "meta",
    "portable",
    "quick_xla_flags",
    "read_json",
    "read_previous",
    "require",
    "resumable",
    "resume",
    "section_main",
    "write_partial",
    "slugify",
    "split_done",
    "target",
    "with_meta",
    "write_json",
]
