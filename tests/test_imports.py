"""The import graph of the project: no cycle, and no import placed to dodge one.

Every module of ``sim`` and ``controllers`` is parsed (ast, not imported), and each of its
imports of a project module becomes an edge, function-level imports included:

- no cycle between modules;
- no cycle between packages: every module counts as the package below the top that holds
  it, its subpackages included (``sim.grading.remote`` is ``sim.grading``,
  ``sim.exercises.ex2.env`` is ``sim.exercises``; a module of ``sim`` itself,
  ``sim.scenario``, is its own node);
- a function-level import of a project module only in an entry point (the CLI modules,
  the lazy top-level ``sim`` namespace), or on a line whose comment names the heavy or
  optional dependency it defers (one of ``HEAVY``).

Imports under ``if TYPE_CHECKING:`` are annotations only (never run) and make no edge.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "controllers")
# What a function-level import may defer, named in the comment on its line.
HEAVY = ("gymnasium", "matplotlib", "ray", "torch", "rerun", "sympy", "mujoco", "numba")
# Entry points: they may import late (a CLI loads only what its command needs; the
# top-level namespace imports its names on first use).
ENTRY_POINTS = ("sim", "sim.__main__", "sim.cli", "sim.sweep.sweep_cli",
                "sim.grading.grade_cli")

@dataclass(frozen=True)
class Import:
    """One import of a project module."""

    source: str  # the importing module
    target: str  # the imported module
    line: int
    function_level: bool
    comment: str  # the comment on its line, if any


def module_name(path: Path, root: Path = ROOT) -> str:
    """``sim/sweep/run.py`` -> ``sim.sweep.run``; a package's ``__init__`` is the package."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> file, for every module of the project's packages."""
    return {module_name(p, root): p for pkg in PACKAGES for p in sorted((root / pkg).rglob("*.py"))}


def _type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _targets(node: ast.Import | ast.ImportFrom, source: str, is_package: bool,
             modules: Mapping[str, Path]) -> list[str]:
    """The project modules an import statement loads (the deepest module each names)."""
    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    if isinstance(node, ast.Import):
        return [m for a in node.names if (m := known(a.name))]
    base = node.module or ""
    if node.level:
        package = source if is_package else source.rpartition(".")[0]
        for _ in range(node.level - 1):
            package = package.rpartition(".")[0]
        base = f"{package}.{base}" if base else package
    if known(base) is None:  # not a project module
        return []
    out = []
    for a in node.names:
        target = f"{base}.{a.name}" if f"{base}.{a.name}" in modules else known(base)
        if target:
            out.append(target)
    return out


def imports_of(source: str, text: str, modules: Mapping[str, Path], *,
               is_package: bool = False) -> list[Import]:
    """Every import of a project module in ``text``, function-level ones marked."""
    lines = text.splitlines()
    out: list[Import] = []

    def walk(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child.test):
                for other in child.orelse:
                    walk(other, in_function)
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                line = lines[child.lineno - 1]
                comment = line.partition("#")[2] if "#" in line else ""
                for target in _targets(child, source, is_package, modules):
                    if target != source:
                        out.append(Import(source, target, child.lineno, in_function, comment))
            walk(child, in_function or isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    walk(ast.parse(text), False)
    return out


def node_of(module: str, packages: Iterable[str]) -> str:
    """The package-graph node of ``module``: the package below the top that holds it."""
    parts = module.split(".")
    pkgs = set(packages)
    for n in range(2, len(parts) + 1):
        name = ".".join(parts[:n])
        if name in pkgs and (n < len(parts) or module in pkgs):
            return name
    return module


def cycles(graph: Mapping[str, Iterable[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.add(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        found.append(frozenset(component))
    return found


@dataclass(frozen=True)
class Graph:
    """The project's imports, as module and package graphs."""

    imports: list[Import]
    modules: dict[str, set[str]]
    packages: dict[str, set[str]]


def graph(sources: Mapping[str, str], package_names: Iterable[str]) -> Graph:
    """The graphs of ``sources`` (module name -> text; ``package_names``: the packages)."""
    pkgs = set(package_names)
    names = {m: Path(m) for m in sources}
    imports = [i for m, text in sources.items()
               for i in imports_of(m, text, names, is_package=m in pkgs)]
    modules: dict[str, set[str]] = {m: set() for m in sources}
    packages: dict[str, set[str]] = {}
    for i in imports:
        modules[i.source].add(i.target)
        a, b = node_of(i.source, pkgs), node_of(i.target, pkgs)
        packages.setdefault(a, set())
        if a != b:
            packages[a].add(b)
    return Graph(imports, modules, packages)


def dodging(imports: Iterable[Import], *, exempt: Iterable[str] = ()) -> list[str]:
    """Function-level project imports outside entry points, with no heavy dependency named."""
    skip = set(ENTRY_POINTS) | set(exempt)
    return [f"{i.source}:{i.line} imports {i.target} inside a function"
            for i in imports if i.function_level and i.source not in skip
            and not any(h in i.comment for h in HEAVY)]


def _project() -> Graph:
    files = project_modules()
    pkgs = {m for m, p in files.items() if p.name == "__init__.py"}
    return graph({m: p.read_text(encoding="utf-8") for m, p in files.items()}, pkgs)


@pytest.fixture(scope="module")
def project() -> Graph:
    return _project()


def test_no_cycle_between_modules(project):
    assert [sorted(c) for c in cycles(project.modules)] == []


def test_no_cycle_between_packages(project):
    assert [sorted(c) for c in cycles(project.packages)] == []


def test_no_function_level_import_dodges_a_cycle(project):
    assert dodging(project.imports) == []


def test_every_project_module_is_parsed(project):
    assert {"sim", "sim.scenario", "sim.exercises", "controllers"} <= set(project.modules)
    assert len(project.imports) > 100  # the walk sees the imports, function-level ones too


# --- the test's own checks, on synthetic module graphs ------------------------------------

_PKGS = {"p", "p.a", "p.b"}


def _synthetic(**sources: str) -> Graph:
    return graph({name.replace("__", "."): text for name, text in sources.items()}, _PKGS)


def test_a_cycle_between_modules_is_found():
    g = _synthetic(p="", p__x="import p.y\n", p__y="from p import x\n", p__z="import p.x\n")
    assert cycles(g.modules) == [frozenset({"p.x", "p.y"})]


def test_a_function_level_import_is_an_edge_and_is_flagged():
    g = _synthetic(p="", p__x="import p.y\n", p__y="def f():\n    from p import x\n")
    assert cycles(g.modules) == [frozenset({"p.x", "p.y"})]
    assert dodging(g.imports) == ["p.y:2 imports p.x inside a function"]


def test_a_comment_naming_the_heavy_dependency_allows_a_late_import():
    g = _synthetic(p="", p__x="", p__y="def f():\n    from p import x  # sympy, slow to import\n")
    assert dodging(g.imports) == []


def test_a_cycle_between_packages_is_found_though_modules_have_none():
    g = _synthetic(p="", p__a="", p__a__one="import p.b.two\n", p__b="",
                   p__b__two="", p__b__three="from p.a import one\n")
    assert cycles(g.modules) == []
    assert cycles(g.packages) == [frozenset({"p.a", "p.b"})]


def test_a_subpackage_is_its_package_in_the_package_graph():
    # p.a.x imports p.b, which imports p.a.y: no module cycle, and p.a.x / p.a.y are both
    # p.a, so the packages p.a and p.b form one.
    g = _synthetic(p="", p__a="", p__a__x="", p__a__x__one="import p.b.two\n", p__a__y="",
                   p__a__y__three="", p__b="", p__b__two="from p.a.y import three\n")
    assert cycles(g.modules) == []
    assert cycles(g.packages) == [frozenset({"p.a", "p.b"})]


def test_type_checking_imports_make_no_edge():
    g = _synthetic(p="", p__x="import p.y\n",
                   p__y="from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import p.x\n")
    assert cycles(g.modules) == []


def test_relative_imports_resolve():
    g = _synthetic(p="", p__r="from . import s\n", p__s="from .r import thing\n")
    assert cycles(g.modules) == [frozenset({"p.r", "p.s"})]
