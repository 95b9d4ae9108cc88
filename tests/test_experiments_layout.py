"""experiments/: one subfolder per subject, one command-line pattern (experiments.cli), and every
``python -m experiments.X`` the docs and the Makefile name is a module that exists."""

from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

import pytest

from experiments import cli

ROOT = Path(__file__).resolve().parent.parent
EXP = ROOT / "experiments"
SUBJECTS = ("tabular", "dp", "classic_control", "mjx", "bench")
COMMAND = re.compile(r"-m (experiments(?:\.\w+)+)")  # python -m, $(PY) -m
GENERATED = re.compile(r"<!-- table:\w+ -->.*?<!-- /table -->", re.S)  # rendered from JSON


def scripts() -> list[Path]:
    return sorted(p for p in EXP.rglob("*.py") if p.name != "__init__.py")


def test_only_subfolders_and_the_shared_cli_at_the_top():
    top = sorted(p.name for p in EXP.glob("*.py"))
    assert top == ["__init__.py", "cli.py"]
    for sub in SUBJECTS:
        init = EXP / sub / "__init__.py"
        assert init.is_file(), sub
        assert "__all__" in init.read_text(), f"{sub}/__init__.py states no __all__"


def test_every_script_parses_arguments_one_way():
    """No tyro, no bare ArgumentParser outside experiments.cli (the GPU report's and the table
    renderer's own parsers are kept: neither writes results under ``--out``); every ``main``
    takes ``argv``."""
    for path in scripts():
        rel = path.relative_to(ROOT).as_posix()
        text = path.read_text()
        assert "tyro" not in text, rel
        own = ("experiments/cli.py", "experiments/bench/gpu_report.py",
               "experiments/bench/make_tables.py")  # fmt: skip
        if rel not in own:
            assert "ArgumentParser(" not in text, f"{rel}: use experiments.cli.parser"
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef) and node.name == "main":
                assert [a.arg for a in node.args.args][:1] == ["argv"], f"{rel}: main(argv)"


@pytest.mark.parametrize(
    "module", ["experiments.tabular.windy", "experiments.dp.solve", "experiments.mjx.train"]
)
def test_help_names_the_module_command(module, capsys):
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: python -m {module} ")


def test_shared_flags():
    p = cli.parser("doc", "experiments.x", out="results/x", quick="small", seeds=3)
    a = p.parse_args([])
    assert (a.out, a.quick, a.seeds) == (Path("results/x"), False, 3)
    a = p.parse_args(["--out", "/tmp/y", "--quick", "--seeds", "5"])
    assert (a.out, a.quick, a.seeds) == (Path("/tmp/y"), True, 5)
    bare = cli.parser(None).parse_args([])
    assert bare.out is None and not hasattr(bare, "quick") and not hasattr(bare, "seeds")
    with pytest.raises(SystemExit):
        cli.parser(None, out=cli.REQUIRED).parse_args([])
    with pytest.raises(ValueError, match="seeds"):
        cli.parser(None, seeds=0)


def test_every_documented_command_exists():
    files = [ROOT / "README.md", ROOT / "Makefile", *sorted((ROOT / "docs").glob("*.md"))]
    seen = set()
    for f in files:
        text = GENERATED.sub("", f.read_text())
        for module in COMMAND.findall(text):
            seen.add(module)
            assert importlib.util.find_spec(module) is not None, f"{f.name}: {module}"
    assert {"experiments.dp.solve", "experiments.bench.gpu_report"} <= seen


def test_tabular_summarize_chunks_agree_with_one_aggregate():
    """Chunked over configurations (tiny ``max_elems``), the summary equals one ``aggregate``
    call, scalar fields (``num_diverged``) included."""
    import numpy as np

    from experiments.tabular.common import summarize
    from jaxrl.workflow.stats import aggregate

    x = np.random.default_rng(0).normal(size=(6, 5))  # [seeds, configurations]
    whole = aggregate(x, axis=0, num_resamples=50)
    for max_elems in (10**9, 100):  # one chunk; chunks of 1 configuration
        got = summarize(x, axis=0, num_resamples=50, max_elems=max_elems)
        assert got.mean.shape == got.num_diverged.shape == (5,)
        np.testing.assert_allclose(got.mean, whole.mean)
        np.testing.assert_allclose(got.iqm, whole.iqm)
        np.testing.assert_array_equal(got.num_diverged, 0)


MACHINE_PATH = re.compile(r"(?<![\w.~])/(?:work|root|home|opt|mnt|scratch|Users)/\w")


def test_no_committed_file_names_a_folder_of_a_machine():
    """Code, docs and data name paths inside the repository (or a user's own), never a folder
    of the machine they were written on."""
    import subprocess

    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout")
    bad = []
    for name in listed.stdout.splitlines():
        path = ROOT / name
        if path.suffix in (".png", ".npz") or not path.is_file():
            continue
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if MACHINE_PATH.search(line) and "MACHINE_PATH" not in line:
                bad.append(f"{name}:{i}: {line.strip()[:100]}")
    assert bad == []
