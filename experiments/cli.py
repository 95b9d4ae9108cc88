"""The one command-line pattern of every experiment script: ``argparse``, recurring flags named once.

Every script in ``experiments/`` is a module run as ``python -m experiments.<sub>.<name>`` with

.. code-block:: python

    def main(argv: Sequence[str] | None = None) -> ...:
        p = cli.parser(__doc__, __spec__.name, out="results/NAME", quick="small sizes", seeds=4)
        p.add_argument(...)  # the script's own flags
        args = p.parse_args(argv)
        ...

    if __name__ == "__main__":
        main()

so it can be called from Python with an explicit ``argv`` list as well as from the shell. The
recurring flags mean the same everywhere:

* ``--out DIR``: where the script writes its results (``None`` default: the script picks a
  folder; :data:`REQUIRED`: the flag must be given, as for the benchmark sections);
* ``--quick``: small sizes for a CPU smoke run (numbers then mean nothing);
* ``--seeds N``: independent runs (seeds) per configuration.
"""

from __future__ import annotations

import argparse
from pathlib import Path

REQUIRED = object()  # ``out=REQUIRED``: ``--out`` has no default and must be given

__all__ = ["REQUIRED", "parser"]


def parser(
    doc: str | None,
    module: str | None = None,
    *,
    out: str | Path | None | object = None,
    quick: str | None = None,
    seeds: int | None = None,
) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` for ``python -m module`` with the shared flags that are asked for.

    ``doc`` (the module docstring) is the help text, shown as written. ``out``: the default of
    ``--out`` (a path, ``None`` for "the script decides", :data:`REQUIRED` for none); ``quick``:
    the help of ``--quick`` (no flag when ``None``); ``seeds``: the default of ``--seeds`` (no
    flag when ``None``).
    """
    if seeds is not None and (not isinstance(seeds, int) or seeds < 1):
        raise ValueError(f"seeds: the default number of seeds must be an int >= 1, got {seeds!r}")
    p = argparse.ArgumentParser(
        prog=f"python -m {module}" if module else None,
        description=doc,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    if out is REQUIRED:
        p.add_argument("--out", type=Path, required=True, metavar="DIR", help="where results go")
    else:
        default = None if out is None else Path(out)
        shown = "chosen by the script" if default is None else default
        p.add_argument(
            "--out", type=Path, default=default, metavar="PATH", help=f"where results go ({shown})"
        )
    if quick is not None:
        p.add_argument("--quick", action="store_true", help=quick)
    if seeds is not None:
        p.add_argument("--seeds", type=int, default=seeds, help="runs (seeds) per configuration")
    return p
