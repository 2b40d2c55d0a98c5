"""The pages cannot drift: their Python runs, their links resolve, the README is a front page.

Each page's ```python blocks run in order as one script, in a fresh interpreter, from a
folder laid out as ``testbed examples .`` lays it (scenarios/, submissions/), the
folder the pages' commands assume. A block not meant to run is marked ```text.
"""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap

import pytest
import yaml

from tests.conftest import ROOT

DOCS = ROOT / "docs"
README = ROOT / "README.md"
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```$", re.M | re.S)
LINK = re.compile(r"\]\(([^)\s]+)\)")


def pages():
    skip = {"_build", "_generated", "_ext"}
    return sorted(p for p in DOCS.rglob("*.md") if not skip & set(p.relative_to(DOCS).parts))


def blocks(path):
    return [(lang.strip(), body) for lang, body in FENCE.findall(path.read_text(encoding="utf-8"))]


def _name(path):
    return str(path.relative_to(ROOT))


WITH_PYTHON = [p for p in [README, *pages()] if any(lang == "python" for lang, _ in blocks(p))]


def test_the_pages_have_code_to_run():
    assert {_name(p) for p in WITH_PYTHON} >= {
        "README.md", "docs/write-a-law.md", "docs/plugins.md", "docs/python-api.md",
        "docs/environments.md"}


def run_page(path, folder):
    """The page's python blocks, in order, as one script run in ``folder``."""
    code = "\n\n".join(textwrap.dedent(body) for lang, body in blocks(path) if lang == "python")
    script = folder / "page.py"
    script.write_text(code, encoding="utf-8")
    return subprocess.run([sys.executable, str(script)], cwd=folder, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("path", WITH_PYTHON, ids=_name)
def test_a_pages_python_blocks_run(path, tmp_path):
    from sim import scaffold

    scaffold.copy_examples(tmp_path)
    proc = run_page(path, tmp_path)
    assert proc.returncode == 0, f"{_name(path)}:\n{proc.stderr[-3000:]}"


def test_a_page_whose_code_is_wrong_fails(tmp_path):
    """run_page is not vacuous: a block that fails, after one that runs, fails the page."""
    page = tmp_path / "bad.md"
    page.write_text("# x\n\n```python\nx = 1\n```\n\ntext\n\n```python\nassert x + 1 == 3\n```\n")
    proc = run_page(page, tmp_path)
    assert proc.returncode == 1 and "AssertionError" in proc.stderr


@pytest.mark.parametrize("path", [README, *pages()], ids=_name)
def test_every_block_names_its_language_and_yaml_parses(path):
    for lang, body in blocks(path):
        assert lang, f"{_name(path)}: a ``` block without a language (```text if not run)"
        if lang == "yaml":
            yaml.safe_load(body)


@pytest.mark.parametrize("path", [README, *pages()], ids=_name)
def test_relative_links_resolve(path):
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        file = target.split("#", 1)[0]
        assert (path.parent / file).exists(), f"{_name(path)}: no such file {file}"


def test_the_readme_is_a_front_page_that_links_to_every_page():
    text = README.read_text(encoding="utf-8")
    assert len(text.encode("utf-8")) <= 8 * 1024
    linked = {(ROOT / t.split("#", 1)[0]).resolve() for t in LINK.findall(text)
              if not re.match(r"[a-z]+:", t)}
    missing = [_name(p) for p in pages() if p.resolve() not in linked and p.name != "index.md"]
    assert not missing, f"README.md links to none of {missing}"


def test_every_page_is_in_a_toctree():
    """A page outside every toctree is a warning of the build; here it names the page."""
    listed = set()
    for page in pages():
        for lang, body in blocks(page):
            if lang == "{toctree}":
                base = page.parent
                listed |= {(base / f"{line.strip()}.md").resolve() for line in body.splitlines()
                           if line.strip() and not line.startswith(":")}
    orphans = [_name(p) for p in pages() if p.resolve() not in listed and p != DOCS / "index.md"]
    assert not orphans
