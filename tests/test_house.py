"""Each exercise lives in its own package: nothing outside it names it.

The Exercise record (sim.registry) is the only index. Outside ``sim/exercises/<name>/``
no module of ``sim`` imports the exercise's package, and no code names it: no string
constant (docstrings aside, which may point a reader to it) equals the exercise's
name, one of its controller types or its environments' names, or starts with its
package path. Allowed: the registry's list of built-in packages (the index itself),
and scenario file names (``ex3.yaml`` is a data file that a benchmark times).

The exam's laws (controllers/) and closed forms (sim/analytic, sim/symbolic) are not the
judge's side: they are named for the laws and robots they compute, and stay out of this.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

from sim import registry
from tests.test_imports import ROOT, imports_of, module_name, project_modules

INDEX = "sim.registry"  # the one module that lists the built-in exercises


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            first = node.body[0] if node.body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def _names(text: str, names: set[str], package: str) -> Iterable[tuple[int, str]]:
    tree = ast.parse(text)
    skip = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip:
            v = node.value
            if v in names or v == package or v.startswith(f"{package}.") \
                    or v.startswith(f"{package}:"):
                yield node.lineno, v


def naming(exercise: str, names: set[str], sources: dict[str, str]) -> list[str]:
    """Where a module outside ``sim.exercises.<exercise>`` imports or names it."""
    package = f"sim.exercises.{exercise}"
    modules = {m: Path(m) for m in sources}
    out = []
    for m, text in sources.items():
        if m == package or m.startswith(f"{package}.") or not m.startswith("sim"):
            continue
        for i in imports_of(m, text, modules, is_package=m in modules):
            if i.target == package or i.target.startswith(f"{package}."):
                out.append(f"{m}:{i.line} imports {i.target}")
        if m != INDEX:
            out += [f"{m}:{line} names {v!r}" for line, v in _names(text, names, package)]
    return out


def _own_names(e: registry.Exercise) -> set[str]:
    envs = {env_id.split("/")[-1].rsplit("-v", 1)[0] for env_id in e.environments}
    return {e.name, *e.controllers, *envs}


@pytest.fixture(scope="module")
def sources() -> dict[str, str]:
    return {m: p.read_text(encoding="utf-8") for m, p in project_modules().items()}


@pytest.mark.parametrize("exercise", [e for e in registry.all_exercises()
                                      if e.experiment_class().__module__.startswith("sim.")],
                         ids=lambda e: e.name)
def test_no_module_outside_an_exercise_names_it(exercise, sources):
    assert naming(exercise.name, _own_names(exercise), sources) == []


def test_the_walk_finds_an_import_and_a_name_outside_the_package():
    sources = {
        "sim.exercises.ex9": "",
        "sim.exercises.ex9.exercise": "X = 'ex9'\n",  # its own package may
        "sim.report": "from sim.exercises.ex9 import exercise\nKIND = 'my_type'\n",
        "sim.bench.suite": "'''Times ex9.'''\nFILE = 'ex9.yaml'\nLAW = 'sim.exercises.ex9:L'\n",
        "sim.registry": "BUILTIN = ('sim.exercises.ex9',)\n",
    }
    assert naming("ex9", {"ex9", "my_type"}, sources) == [
        "sim.report:1 imports sim.exercises.ex9.exercise",
        "sim.report:2 names 'my_type'",
        "sim.bench.suite:3 names 'sim.exercises.ex9:L'",
    ]


def test_every_builtin_exercise_is_a_package_of_its_own():
    for e in registry.all_exercises():
        module = e.experiment_class().__module__
        if module.startswith("sim."):
            assert module == f"sim.exercises.{e.name}.exercise"
            assert (ROOT / "sim" / "exercises" / e.name / "__init__.py").is_file()
            assert module_name(ROOT / "sim" / "exercises" / e.name / "exercise.py") == module
