"""The judge's loading of the law under test: ``FILE.py:Class`` specs, and which law runs.

The caller's law (``testbed run --law``, an API caller's class) wins over the scenario's
``controller.law``, which wins over the exam's own law of the controller type. A law that
raises while it is built fails at step 0 (sim.law.LawError).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco

from sim.errors import ScenarioError
from sim.law import LawError
from sim.law_failures import raised_where
from sim.plugins import import_file

# What a caller may name as the law under test: a spec string, a factory
# ``(model, setup) -> law`` (a class, or e.g. a proxy running the law in another
# process), or None for the scenario's own.
LawChoice = str | Callable[[mujoco.MjModel, dict[str, Any]], Any] | None


def split_spec(spec: str) -> tuple[str, str]:
    """``"FILE.py:Class"`` or ``"package.module:Class"`` -> (target, class name).

    Raises:
        ValueError: no ``:Class`` part.
    """
    target, sep, name = spec.rpartition(":")
    if not sep or not target or not name.isidentifier():
        raise ValueError(f"expected FILE.py:Class or package.module:Class, got {spec!r}")
    return target, name


def load_class(spec: str, *, base: Path | None = None, source: str | None = None,
               key: str = "controller.law") -> type:
    """Import the law class named by ``spec``.

    Args:
        spec: ``"FILE.py:Class"`` (FILE relative to ``base``, or absolute) or
            ``"package.module:Class"``.
        base: folder of the scenario file, for relative files.
        source: the scenario file, for messages.
        key: the key the spec came from, for messages (``controller.law`` or ``--law``).

    Raises:
        ScenarioError: the spec is malformed, the file or module cannot be imported, or
            it has no such class (exit status 2).
    """
    try:
        target, name = split_spec(spec)
    except ValueError as exc:
        raise ScenarioError(str(exc), source=source, key=key) from None
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_absolute() and base is not None:
            path = base / path
        if not path.is_file():
            raise ScenarioError(f"no such law file {str(path)!r}", source=source, key=key)
        module = import_file(path, source=source, key=key, prefix="testbed_law")
        label = str(path)
    else:
        try:
            module = importlib.import_module(target)
        except Exception as exc:
            raise ScenarioError(f"cannot import module {target!r}: {type(exc).__name__}: {exc}",
                                source=source, key=key) from None
        label = target
    cls = getattr(module, name, None)
    if not inspect.isclass(cls):
        raise ScenarioError(f"expected a class {name!r} in {label!r}, got "
                            f"{'nothing' if cls is None else type(cls).__name__}",
                            source=source, key=key)
    for method in ("reset", "__call__"):
        if not any(callable(vars(k).get(method)) for k in cls.__mro__[:-1]):
            raise ScenarioError(f"expected class {name!r} in {label!r} to define {method}"
                                f"(model, data)", source=source, key=key)
    return cls


def label_of(factory: Any) -> str:
    """``module:Class`` of a law factory given as an object (a class, a proxy's factory)."""
    return f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', '?')}"


def resolve(choice: LawChoice, *, scenario_law: str | None, builtin: str, source: str,
            ) -> tuple[Callable[[mujoco.MjModel, dict[str, Any]], Any], str]:
    """The factory of the law under test and its label.

    ``choice`` (the caller's, e.g. ``testbed run --law``) wins over the scenario's
    ``controller.law``, which wins over the exam's ``builtin`` law. A spec given by the
    caller is relative to the working folder; the scenario's, to the scenario file.

    Raises:
        ScenarioError: a spec that cannot be loaded (exit status 2).
    """
    if choice is not None and not isinstance(choice, str):
        return choice, label_of(choice)
    if isinstance(choice, str):
        return load_class(choice, base=Path.cwd(), source=source, key="--law"), choice
    if scenario_law is not None:
        base = Path(source).parent if source else Path.cwd()
        return load_class(scenario_law, base=base, source=source), scenario_law
    return load_class(builtin, source=source), builtin


def instantiate(factory: Callable[[mujoco.MjModel, dict[str, Any]], Any], model: mujoco.MjModel,
                setup: dict[str, Any]) -> Any:
    """``factory(model, setup)``; a law that raises here fails at step 0 (LawError)."""
    try:
        return factory(model, setup)
    except LawError:
        raise
    except Exception as exc:
        err = LawError(f"{type(exc).__name__}: {exc} (in __init__)",
                       where=raised_where(exc, factory))
        raise err from exc
