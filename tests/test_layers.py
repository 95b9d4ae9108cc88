"""The import graph of the project's packages (every ``import``, function-level and
``TYPE_CHECKING`` ones included, read with ``ast``) has no cycle, and its layers point one way:
``envs`` <- the ``jaxrl`` library <- ``jaxrl.workflow`` <- ``jaxrl.cli``; ``experiments`` and
``benchmarks`` on top, imported by neither ``envs`` nor ``jaxrl``."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("jaxrl", "envs", "experiments", "benchmarks")

# Outside jaxrl/cli, only these import the command line: `python -m jaxrl`, and the benchmark
# that times the `jaxrl train` driver itself.
CLI_USERS = {"jaxrl.__main__", "experiments.bench.workflow"}


def _modules(root: Path = ROOT) -> dict[str, Path]:
    mods = {}
    for top in PACKAGES:
        for f in sorted((root / top).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """``{module: modules it imports}`` among the project's modules; ``from pkg import name``
    counts as an import of ``pkg.name`` when that is a module, else of ``pkg``. A module's
    imports of its own parent packages are left out (Python runs them first anyway)."""
    mods = _modules(root)

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {m: set() for m in mods}
    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for name in names:
                target = resolve(name)
                if target and target != m and not m.startswith(target + "."):
                    graph[m].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


GRAPH = import_graph()


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _edges(source, target) -> list[str]:
    return sorted(f"{m} -> {t}" for m, ts in GRAPH.items() if source(m) for t in ts if target(t))


def test_the_graph_is_read():  # (a parser that saw nothing would pass every test below)
    assert "jaxrl.workflow.build" in GRAPH["jaxrl.workflow.policy"]
    assert "jaxrl.cli.segments" in GRAPH["jaxrl.cli.train"]
    assert "envs.tabular.gridworld" in GRAPH["envs.tabular.problems"]


def test_no_import_cycles():
    assert cycles(GRAPH) == []


def test_cycle_finder_finds_a_function_level_cycle(tmp_path):
    (tmp_path / "jaxrl").mkdir()
    (tmp_path / "jaxrl" / "a.py").write_text("import jaxrl.b\n")
    (tmp_path / "jaxrl" / "b.py").write_text("def f():\n    from jaxrl import a\n")
    (tmp_path / "jaxrl" / "c.py").write_text("from . import a\n")
    assert cycles(import_graph(tmp_path)) == [["jaxrl.a", "jaxrl.b"]]


def test_only_the_cli_imports_the_cli():
    outside = lambda m: not _in(m, "jaxrl.cli") and m not in CLI_USERS  # noqa: E731
    assert _edges(outside, lambda t: _in(t, "jaxrl.cli")) == []


def test_envs_import_nothing_of_the_repository_but_envs():
    assert _edges(lambda m: _in(m, "envs"), lambda t: not _in(t, "envs")) == []


def _library(m: str) -> bool:
    """The jittable library: jaxrl's modules but the root, the workflow and the command line."""
    upper = ("jaxrl.workflow", "jaxrl.cli", "jaxrl.__main__")
    return _in(m, "jaxrl") and m != "jaxrl" and not any(_in(m, p) for p in upper)


def test_the_library_imports_neither_the_workflow_nor_the_cli():
    upper = lambda t: _in(t, "jaxrl.workflow") or _in(t, "jaxrl.cli")  # noqa: E731
    assert _edges(_library, upper) == []


def test_nothing_in_envs_or_jaxrl_imports_experiments_or_benchmarks():
    lower = lambda m: _in(m, "envs") or _in(m, "jaxrl")  # noqa: E731
    upper = lambda t: _in(t, "experiments") or _in(t, "benchmarks")  # noqa: E731
    assert _edges(lower, upper) == []
