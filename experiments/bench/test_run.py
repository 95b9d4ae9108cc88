"""Record a run of the test suite on this machine: counts and wall-clock, with the device and
JAX version it ran on (``docs/testing.md`` renders the records of every device).

    make test 2>&1 | tee test_log.txt
    python -m experiments.bench.test_run --log test_log.txt --wall-s 410 \\
        --ran "make test" --out benchmarks/<device-slug>

``--log`` is pytest's output (its closing line ``N passed, M skipped ... in T s`` is read);
``--wall-s`` is the wall-clock of the whole command (installing the environment included, if
it did); ``--ran`` is that command as typed. Writes ``test_run.json``.
"""

from __future__ import annotations

import re
from pathlib import Path

from experiments import cli
from experiments.bench.common import with_meta, write_json

NAME = "test_run"
OUTCOMES = ("passed", "failed", "errors", "skipped", "deselected", "xfailed", "xpassed")


def parse_summary(text: str) -> dict:
    """Counts and pytest's own time from the closing line of pytest's output, e.g.
    ``"7 failed, 887 passed, 6 skipped, 8 errors in 165.14s (0:02:45)"``."""
    for line in reversed(text.splitlines()):
        found = re.search(r"\bin ([0-9.]+)s\b", line)
        counts = re.findall(r"(\d+) (passed|failed|errors?|skipped|deselected|x\w+)", line)
        if found and counts:
            by_name = {(k if k != "error" else "errors"): int(v) for v, k in counts}
            return {**{k: by_name.get(k, 0) for k in OUTCOMES}, "pytest_s": float(found[1])}
    raise ValueError("no pytest summary line ('N passed ... in T s') in the log")


def main(argv: list[str] | None = None) -> dict:
    p = cli.parser(__doc__, __spec__.name, out=cli.REQUIRED)
    p.add_argument("--log", type=Path, required=True, help="pytest's output")
    p.add_argument("--wall-s", type=float, required=True, help="wall-clock of the command")
    p.add_argument("--ran", required=True, help="the command that ran the suite, as typed")
    a = p.parse_args(argv)
    row = {"ran": a.ran, **parse_summary(a.log.read_text()), "wall_s": a.wall_s}
    result = {"rows": [row], "complete": True}
    write_json(a.out / f"{NAME}.json", with_meta(NAME, False, a.wall_s, result, argv))
    print(row, flush=True)
    return result


if __name__ == "__main__":
    main()
