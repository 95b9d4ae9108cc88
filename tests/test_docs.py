"""The documentation is tested: every ```python block runs, every relative link resolves.

* ``test_python_block[FILE-I]`` runs the ``I``-th ```python block (0-based) of ``FILE``
  (``README.md`` and every ``docs/*.md`` present at collection time). Each block runs in
  the pytest process, in a fresh namespace of its own (a block never sees another block's
  names, so each one is runnable on its own as written), with a temporary directory as the
  working directory (files a block writes go there) and the repository root on
  ``sys.path``. A block whose first line is ``# docs: skip (reason)`` is reported as skipped
  with that reason (for code that needs a GPU or runs for minutes). A block counts as done
  when the computations it dispatched have finished (JAX runs them asynchronously), and JAX
  settings it changed (``jax_enable_x64``, the persistent compilation cache that ``jaxrl
  train`` switches on, ...) are restored after it, so no block changes the ones after it.
* ``test_links[FILE]`` checks every relative link and image of ``FILE`` (Markdown
  ``[text](target)``, ``![alt](target)``, reference definitions ``[id]: target`` and HTML
  ``src=``/``href=``): the target, without its ``#anchor``, must be a file or folder of the
  repository that git does not ignore. Links inside code are not links.

Select a page with ``-k``: ``pytest tests/test_docs.py -k README`` or ``-k envs.md``.
"""

from __future__ import annotations

import re
import subprocess
import sys
import types
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.experimental.compilation_cache import compilation_cache

from tests.jax_config import restored_jax_config

ROOT = Path(__file__).resolve().parent.parent
SKIP = re.compile(r"#\s*docs:\s*skip\b\s*(?:\((?P<reason>.*)\))?")
FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^`\s]*)[^\n]*$")
INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
LINK = re.compile(
    r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?(?P<target>[^)\s>]+)>?(?:\s+[\"'(][^)]*)?\)"
)
REF_DEF = re.compile(r"^[ ]{0,3}\[[^\]]+\]:\s*<?(?P<target>\S+?)>?(?:\s.*)?$", re.M)
HTML = re.compile(r"""\b(?:src|href)\s*=\s*["'](?P<target>[^"']+)["']""")
EXTERNAL = re.compile(r"^(?:[a-zA-Z][a-zA-Z0-9+.-]*:|//|#)")  # a scheme, protocol-relative, anchor


class Block(NamedTuple):
    path: Path
    index: int  # 0-based among the file's python blocks
    line: int  # 1-based line of the opening fence
    code: str


def doc_files() -> list[Path]:
    """README.md and every docs/*.md that exists now (pages are added over time)."""
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    return [f for f in files if f.is_file()]


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def split_fences(text: str) -> tuple[list[tuple[int, str, str]], str]:
    """``([(line, info, code)], prose)``: the fenced blocks, and the text with them blanked.

    A fence closes on a line of the same character at least as long (CommonMark); an
    unclosed fence runs to the end of the file.
    """
    blocks, prose, lines = [], [], text.splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            prose.append(lines[i])
            i += 1
            continue
        fence, indent = m["fence"], len(m["indent"].expandtabs())
        start, body = i + 1, []
        i += 1
        while i < len(lines):
            close = FENCE.match(lines[i])
            if (
                close
                and close["fence"][0] == fence[0]
                and len(close["fence"]) >= len(fence)
                and not close["info"]
            ):
                break
            body.append(lines[i])
            i += 1
        i += 1
        # Dedent a block inside a list item by its fence's indentation.
        code = "\n".join(line[indent:] if line[:indent].strip() == "" else line for line in body)
        blocks.append((start, m["info"].lower(), code + "\n"))
        prose.extend([""] * (len(body) + 2))
    return blocks, "\n".join(prose)


def python_blocks(path: Path) -> list[Block]:
    fenced, _ = split_fences(path.read_text(encoding="utf-8"))
    code = [(line, body) for line, info, body in fenced if info == "python"]
    return [Block(path, i, line, body) for i, (line, body) in enumerate(code)]


def links(path: Path) -> list[tuple[int, str]]:
    """``[(line, target)]`` of every relative link or image outside code."""
    _, prose = split_fences(path.read_text(encoding="utf-8"))
    prose = INLINE_CODE.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), prose)
    found = []
    for pattern in (LINK, REF_DEF, HTML):
        for m in pattern.finditer(prose):
            target = m["target"]
            if not EXTERNAL.match(target):
                found.append((m.start(), target))
    return [(prose.count("\n", 0, start) + 1, target) for start, target in sorted(found)]


def _ignored(paths: list[Path], root: Path) -> set[Path]:
    """The paths git ignores (empty when git or the repository is unavailable)."""
    if not paths or not (root / ".git").exists():
        return set()
    try:
        out = subprocess.run(
            ["git", "check-ignore", "--stdin", "-z"],
            cwd=root,
            input="\0".join(str(p) for p in paths),
            capture_output=True,
            text=True,
            check=False,
        )
    except OSError:
        return set()
    return {Path(p) for p in out.stdout.split("\0") if p}


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    """``"FILE:LINE: target (why)"`` for every relative link of ``path`` that does not resolve
    to a file or folder under ``root`` that git keeps."""
    resolved = [(line, t, (path.parent / t.split("#")[0]).resolve()) for line, t in links(path)]
    ignored = _ignored([p for _, _, p in resolved if p.is_relative_to(root) and p.exists()], root)
    broken = []
    for line, target, full in resolved:
        where = f"{path.relative_to(root).as_posix()}:{line}: {target}"
        if not target.split("#")[0]:
            continue  # an anchor in this page
        if not full.is_relative_to(root):
            broken.append(f"{where} (outside the repository)")
        elif not full.exists():
            broken.append(f"{where} (no such file)")
        elif full in ignored:
            broken.append(f"{where} (ignored by git: not in a clone)")
    return broken


ALL_BLOCKS = [b for f in doc_files() for b in python_blocks(f)]


def run_block(block: Block) -> None:
    """Execute ``block`` in a fresh namespace and wait for the computations it leaves running.
    The code is compiled under the Markdown file's path with its own line numbers, so a
    traceback points at the line of the page."""
    code = "\n" * block.line + block.code  # line k of the block is line `line + k` of the page
    # A real (temporary) module, as a script would have: dataclasses and pickling look up the
    # defining module in sys.modules.
    module = types.ModuleType("__docs__")
    sys.modules["__docs__"] = module
    try:
        exec(compile(code, str(block.path), "exec"), module.__dict__)
        # JAX dispatches asynchronously: a block whose last program is still running would
        # hand its time (and any runtime error) to the next block.
        jax.block_until_ready(_arrays(vars(module)))
    finally:
        sys.modules.pop("__docs__", None)


def _arrays(namespace: dict) -> list[jax.Array]:
    """The JAX arrays among the values of ``namespace`` and inside their pytrees."""
    leaves = jax.tree.leaves(list(namespace.values()))
    return [x for x in leaves if isinstance(x, jax.Array)]


@pytest.mark.parametrize("block", ALL_BLOCKS, ids=[f"{_rel(b.path)}-{b.index}" for b in ALL_BLOCKS])
def test_python_block(block: Block, tmp_path, monkeypatch):
    first = block.code.lstrip().splitlines()[0] if block.code.strip() else ""
    skip = SKIP.match(first)
    if skip:
        reason = (skip["reason"] or "").strip()
        assert reason, f"{_rel(block.path)}:{block.line}: '# docs: skip' needs a (reason)"
        pytest.skip(f"{_rel(block.path)}:{block.line}: {reason}")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(ROOT))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    with restored_jax_config():  # a block must not change later blocks
        run_block(block)


def test_errors_point_at_the_page_line(tmp_path):
    """A failing block's traceback names the Markdown file and the line of the page."""
    page = tmp_path / "page.md"
    page.write_text("# Title\n\n```python\nx = 1\nraise KeyError(x)\n```\n", encoding="utf-8")
    (block,) = python_blocks(page)
    with pytest.raises(KeyError) as info:
        run_block(block)
    frame = info.traceback[-1]
    assert (Path(frame.path), frame.lineno + 1) == (page, 5)  # pytest's lineno is 0-based


def test_block_settings_restored(tmp_path):
    """JAX settings a block changes (here x64 and the persistent compilation cache, as an
    in-process ``jaxrl train`` does) are back to their values after it."""
    page = tmp_path / "page.md"
    page.write_text(
        "```python\nimport jax\n"
        'jax.config.update("jax_enable_compilation_cache", True)\n'
        f'jax.config.update("jax_compilation_cache_dir", {str(tmp_path / "cache")!r})\n'
        'jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)\n'
        'jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)\n'
        'jax.config.update("jax_enable_x64", not jax.config.jax_enable_x64)\n'
        "y = jax.jit(lambda x: x * 3 + 1)(2.0)\n```\n",
        encoding="utf-8",
    )
    (block,) = python_blocks(page)
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
    before = {k: jax.config.values[k] for k in (*names, "jax_enable_x64")}
    compilation_cache.reset_cache()  # a cache opened (or switched off) by an earlier test
    with restored_jax_config():
        run_block(block)
        assert jax.config.values["jax_compilation_cache_dir"] == str(tmp_path / "cache")
    assert {k: jax.config.values[k] for k in before} == before
    written = sorted((tmp_path / "cache").iterdir())
    assert written  # the block's program went into its cache ...
    with restored_jax_config():  # even programs that would qualify for it ...
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
        jax.jit(lambda x: x * 5 - 2)(3.0)
    assert sorted((tmp_path / "cache").iterdir()) == written  # ... stay out of the folder


def test_arrays_found():
    """The arrays a block leaves, at top level or inside pytrees, are what it waits for."""
    x, y = jnp.ones(2), jnp.zeros(3)
    found = _arrays({"x": x, "tree": (1, {"y": y}), "module": jnp, "n": np.ones(2)})
    assert len(found) == 2 and found[0] is x and found[1] is y


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_links(path: Path):
    broken = broken_links(path)
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_broken_links_found(tmp_path):
    """Missing targets and targets outside the repository are reported; anchors, folders and
    existing files are not."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "ok.md").write_text("x", encoding="utf-8")
    page = tmp_path / "docs" / "page.md"
    page.write_text(
        "[a](ok.md#part) [b](missing.md) [c](../../outside.md) [d](#here) [e](../docs)\n"
        "![f](figures/none.png)\n",
        encoding="utf-8",
    )
    assert broken_links(page, root=tmp_path) == [
        "docs/page.md:1: missing.md (no such file)",
        "docs/page.md:1: ../../outside.md (outside the repository)",
        "docs/page.md:2: figures/none.png (no such file)",
    ]


def test_extraction(tmp_path):
    """The extractor finds python blocks (not other languages, not fences inside them) and
    links outside code only; the skip marker needs a reason."""
    page = tmp_path / "page.md"
    page.write_text(
        'Intro [a](x.md) and `[not](code.md)` and ![img](fig.png "title") [web](https://a.b)\n'
        "```python\nprint(1)\n```\n"
        "```bash\necho [no](link.md)\n```\n"
        "- item\n\n  ```python\n  # docs: skip (needs a GPU)\n  x = 1\n  ```\n"
        "````markdown\n```python\nnot a block\n```\n````\n"
        '[ref]: ref/target.md#part\n<img src="html.png">\n[anchor](#local)\n',
        encoding="utf-8",
    )
    blocks = python_blocks(page)
    assert [b.code for b in blocks] == ["print(1)\n", "# docs: skip (needs a GPU)\nx = 1\n"]
    assert [b.line for b in blocks] == [2, 10]
    assert SKIP.match(blocks[1].code)["reason"] == "needs a GPU"
    assert [t for _, t in links(page)] == ["x.md", "fig.png", "ref/target.md#part", "html.png"]


def test_pages_found():
    """README.md and the docs pages are collected, and each page is linked from README.md."""
    files = doc_files()
    assert files and files[0].name == "README.md"
    assert sum(1 for b in ALL_BLOCKS if b.path.name == "README.md") >= 4
    readme = {t.split("#")[0] for _, t in links(ROOT / "README.md")}
    unlinked = [_rel(f) for f in files[1:] if _rel(f) not in readme]
    assert not unlinked, f"docs pages not linked from README.md: {unlinked}"


if __name__ == "__main__":  # python tests/test_docs.py: list the blocks
    for b in ALL_BLOCKS:
        print(f"{_rel(b.path)}-{b.index}  line {b.line}", file=sys.stdout)
