"""Plug-ins: robots, exercises and environments brought from outside the package.

Two ways in, both with no edit to the package:

- a package declares entry points in the groups ``testbed.robots`` and
  ``testbed.exercises`` (pyproject.toml ``[project.entry-points."testbed.robots"]``).
  Each names a RobotDefinition / Exercise record, a list of them, a callable returning
  one or a list, or a module that registers its own on import. They load the first time
  a registry is read.
- a scenario names plug-in files: ``plugins: [my_exercise.py]`` (relative to the scenario
  file). Each is imported once before the scenario is validated; it registers what it
  brings with ``sim.robots.register`` and ``sim.exercises.register``.

Example (examples/plugin_2r/ is a complete plug-in package)::

    from sim import registry, robots
    robots.register(robots.RobotDefinition(name="my_arm", ...))
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import sys
import traceback
from collections.abc import Iterable, Iterator, Mapping
from importlib.metadata import entry_points
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

from sim.errors import ScenarioError, TestbedError

T = TypeVar("T")

# Each plug-in file imported, by resolved path: its module and the bytes it ran, read once.
_FILES: dict[Path, tuple[ModuleType, bytes]] = {}


def import_file(path: Path, *, source: str | None, key: str, prefix: str,
                reuse: bool = False, text: bytes | None = None) -> ModuleType:
    """Import a Python file as a module of its own (kept in sys.modules for pickling).

    The file is read once and those bytes are what runs. ``text``: run these bytes as
    the file instead of reading it (a plug-in read once, see :func:`load_files`). ``reuse``:
    return the module of an
    earlier import of the same file instead of running it again (plug-ins register once;
    a law file is read afresh each time).

    Raises:
        ScenarioError: no such file, or it raised while importing (its line is named).
    """
    resolved = path.resolve()
    module_name = f"{prefix}_{abs(hash(str(resolved))):x}"
    if reuse and module_name in sys.modules:
        return sys.modules[module_name]
    if text is None:
        text = read_file(path, source=source, key=key)
    module_spec = importlib.util.spec_from_loader(module_name, loader=None, origin=str(path))
    if module_spec is None:
        raise ScenarioError(f"cannot import {str(path)!r}", source=source, key=key)
    module = importlib.util.module_from_spec(module_spec)
    module.__file__ = str(path)
    sys.modules[module_name] = module  # dataclasses and pickling look modules up
    try:
        exec(compile(text, str(path), "exec"), module.__dict__)  # noqa: S102 (the file's own code)
    except Exception as exc:
        sys.modules.pop(module_name, None)
        where = traceback.extract_tb(exc.__traceback__)[-1]
        raise ScenarioError(f"cannot import {str(path)!r}: {type(exc).__name__}: {exc} "
                            f"(line {where.lineno})", source=source, key=key) from None
    return module


def read_file(path: Path, *, source: str | None, key: str) -> bytes:
    """The bytes of a Python file to import.

    Raises:
        ScenarioError: no such file, or it cannot be read.
    """
    if not path.is_file():
        raise ScenarioError(f"no such file {str(path)!r}", source=source, key=key)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read {str(path)!r}: {exc.strerror}", source=source,
                            key=key) from None


_SIM_DIR = Path(__file__).resolve().parent


def _library_dirs() -> tuple[str, ...]:
    """Folders whose frames are not a plug-in's own: the testbed, the stdlib, numpy, MuJoCo."""
    import sysconfig

    import mujoco
    import numpy

    dirs = [_SIM_DIR, Path(sysconfig.get_paths()["stdlib"]).resolve()]
    dirs += [Path(m.__file__).resolve().parent for m in (mujoco, numpy) if m.__file__]
    return tuple(f"{d}{'/' if not str(d).endswith('/') else ''}" for d in dirs)


def where_raised(exc: BaseException) -> str:
    """``file:line`` of the innermost frame of ``exc`` in a plug-in's own code.

    The innermost frame outside the testbed, the standard library, numpy and MuJoCo (a
    plug-in's numpy call that raised is placed at the plug-in's line); the innermost
    frame when every frame is theirs.
    """
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "?"
    libraries = _library_dirs()
    own = [f for f in frames if not str(Path(f.filename).resolve()).startswith(libraries)]
    frame = (own or frames)[-1]
    return f"{frame.filename}:{frame.lineno}"


def is_builtin(record: Any) -> bool:
    """Whether a robot or exercise record is the testbed's own (sim.robots, sim.exercises)."""
    module = getattr(record, "__module__", "")
    target = getattr(record, "experiment", None)
    named = target if isinstance(target, str) else getattr(target, "__module__", module)
    return str(named).startswith(("sim.exercises.", "sim.robots."))


@contextlib.contextmanager
def guard(exercise: Any, what: str, *, source: str | None) -> Iterator[None]:
    """Report an exception of a plug-in exercise's own code as bad input (exit 2).

    Around the calls into an exercise's code (its set-up, checks, metrics, variants): a
    plug-in's exception becomes a one-line ScenarioError naming the exercise, what it was
    doing, and the file and line that raised. The testbed's errors pass as they are, and
    so does any exception of a built-in exercise (a bug of the testbed: a traceback).
    """
    try:
        yield
    except TestbedError:
        raise
    except Exception as exc:
        if is_builtin(exercise):
            raise
        name = getattr(exercise, "name", "?")
        raise ScenarioError(f"plug-in exercise {name!r} raised in its {what} at "
                            f"{where_raised(exc)}: {type(exc).__name__}: {exc}",
                            source=source) from exc


def attribute(target: Any) -> Any:
    """``target`` itself, or the object a ``"module:NAME"`` string names (imported now)."""
    if not isinstance(target, str):
        return target
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _paths(files: Iterable[str], source: str) -> list[Path]:
    """The plug-in files a scenario names, relative to its folder."""
    base = Path(source).parent if source and not source.startswith("<") else Path.cwd()
    return [Path(name) if Path(name).is_absolute() else base / name for name in files]


def load_files(files: Iterable[str], *, source: str,
               texts: Mapping[str, bytes] | None = None) -> None:
    """Import the plug-in files a scenario names (relative to its folder), once each.

    ``texts``: the files' bytes as read once elsewhere (:func:`sources`), run instead of
    reading the files again.

    Raises:
        ScenarioError: a file is missing or fails to import (key ``plugins.<i>``).
    """
    for i, path in enumerate(_paths(files, source)):
        resolved = path.resolve()
        if resolved in _FILES:
            continue
        key = f"plugins.{i}"
        if texts is None:
            text = read_file(path, source=source, key=key)
        elif str(resolved) in texts:
            text = texts[str(resolved)]
        else:
            raise ScenarioError(f"plug-in {str(path)!r} was not read before the run",
                                source=source, key=key)
        module = import_file(path, source=source, key=key, prefix="testbed_plugin", reuse=True,
                             text=text)
        _FILES[resolved] = module, text


def sources(files: Iterable[str], *, source: str) -> dict[str, bytes]:
    """The bytes that each plug-in file of a scenario ran here, by resolved path.

    What :func:`load_files` takes as ``texts`` in another process (a Ray worker), so that
    it runs the plug-ins as they were read here, and never reads them again.
    """
    resolved = [path.resolve() for path in _paths(files, source)]
    return {str(r): _FILES[r][1] for r in resolved if r in _FILES}


def entry_point_objects(group: str, kind: type[T]) -> list[T]:
    """The records of type ``kind`` that installed packages declare in entry point ``group``.

    An entry point that fails to load is reported as a warning and skipped: a broken
    plug-in must not stop the built-in robots and exercises from working.
    """
    import warnings

    out: list[T] = []
    for ep in entry_points(group=group):
        try:
            obj: Any = ep.load()
            if callable(obj) and not isinstance(obj, type) and not isinstance(obj, kind):
                obj = obj()
        except Exception as exc:  # a plug-in's own error: name it, keep the rest usable
            warnings.warn(f"testbed plug-in {ep.name!r} ({ep.value}) of {group} failed to "
                          f"load: {type(exc).__name__}: {exc}", stacklevel=2)
            continue
        if isinstance(obj, kind):
            out.append(obj)
        elif isinstance(obj, (list, tuple)):
            out.extend(o for o in obj if isinstance(o, kind))
        # a module registered its own records on import
    return out
