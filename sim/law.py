"""The control-law contract: any law, the exam's or a user's, is a class like this one.

A law maps the state in MjData to a command; the testbed does everything else (stepping,
actuation, recording, checks)::

    class Law:
        def __init__(self, model: mujoco.MjModel, setup: dict): ...
        def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None: ...
        def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]: ...

- ``setup`` is the scenario's data as plain dicts, lists and floats (``setup_of``).
- ``reset`` is called once at t = 0, after mj_forward.
- ``__call__`` is called at the start of each control period, after mj_step1 (positions,
  velocities, the factorized inertia, ``qfrc_bias`` and Jacobians are those of the
  current state). It returns the command: q'_r (one number per dof) for exercise 1,
  which the testbed's velocity loop realizes; one torque or force per actuator, in
  actuator order, for exercises 2 and 3.

A law is named ``"FILE.py:Class"`` (FILE relative to the scenario file, or absolute) or
``"package.module:Class"``. ``load_class`` imports it; ``Actuation`` wraps an instance as
the stepping loop's controller, checking what it returns.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import math
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import mujoco

from sim.errors import ScenarioError, SimulationError
from sim.grading.text import one_line

# What a caller may name as the law under test: a spec string, a factory
# ``(model, setup) -> law`` (a class, or e.g. a proxy running the law in another
# process), or None for the scenario's own.
LawChoice = str | Callable[[mujoco.MjModel, dict[str, Any]], Any] | None


@runtime_checkable
class Law(Protocol):
    """A control law: the state after mj_step1 -> a command (a sequence of floats)."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture what the law needs at t = 0 (after mj_forward)."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """The command of the current state."""


class LawError(SimulationError):
    """The law under test failed: it raised, or returned a wrong or non-finite command.

    Exit status 3, like a diverged run; the message names the law's file and line, the
    step and time, and what the law returned. ``step`` is set by the stepping loop.

    Attributes:
        where: ``file:line`` in the law's source (the frame that raised, or its
            ``__call__``).
        returned: repr of what the law returned ("" when it raised).
    """

    def __init__(self, message: str, *, where: str, returned: str = "", step: int = 0,
                 time: float = 0.0):
        # The law's own text (its exception, its repr): one printable line, capped, as
        # testbed grade shows it, so that it cannot forge a line of a table or a log.
        self.detail = one_line(message)
        self.where = one_line(where)
        self.returned = one_line(returned)
        super().__init__(message, step=step, time=time)
        self.at(step, time)

    def at(self, step: int, time: float) -> LawError:
        """Place the failure at ``step`` (time [s]); returns self."""
        self.step, self.time = step, time
        text = f"law failed at step {step} (t = {time:.6g} s), {self.where}: {self.detail}"
        if self.returned:
            text += f"; it returned {self.returned}"
        self.args = (text,)
        return self


def _describe(value: Any, limit: int = 200) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def source_of(obj: Any) -> str:
    """``file:line`` of a law's ``__call__`` (or of the class), for messages."""
    target = obj if inspect.isclass(obj) else type(obj).__call__
    try:
        file = inspect.getsourcefile(target) or "?"
        line = inspect.getsourcelines(target)[1]
    except (OSError, TypeError):
        return type(obj).__qualname__
    return f"{file}:{line}"


def raised_where(exc: BaseException, law: Any) -> str:
    """``file:line`` of the innermost frame of ``exc`` inside the law's source file."""
    law_file = source_of(law).rsplit(":", 1)[0]
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if f.filename == law_file]
    if not (mine or frames):
        return source_of(law)
    frame = (mine or frames)[-1]
    return f"{frame.filename}:{frame.lineno}"


def law_raised(exc: Exception, law: Any) -> LawError:
    """The LawError of a law that raised ``exc``.

    A LawError raised by the law object itself (a law run in another process, which
    already says where and what) is kept as it is.
    """
    if isinstance(exc, LawError):
        return LawError(exc.detail, where=exc.where, returned=exc.returned)
    return LawError(f"{type(exc).__name__}: {exc}", where=raised_where(exc, law))


def check_command(law: Any, command: Any, size: int) -> None:
    """Raise LawError unless ``command`` is a sequence of ``size`` numbers.

    Finiteness is checked by the stepping loop on the recorded commands (once per chunk
    of steps, vectorized), which also places the failure at its exact step.
    """
    try:
        n = len(command)
    except TypeError:
        raise LawError(f"expected a sequence of {size} numbers, got {type(command).__name__}",
                       where=source_of(law), returned=_describe(command)) from None
    if n != size:
        raise LawError(f"expected {size} numbers, got {n}", where=source_of(law),
                       returned=_describe(command))


def non_finite(law: Any, command: Sequence[float]) -> LawError:
    """The LawError of a command with a NaN or an infinity."""
    bad = [i for i, x in enumerate(command) if not math.isfinite(x)]
    return LawError(f"expected finite numbers, got a non-finite value at item {bad[0]}",
                    where=source_of(law), returned=_describe(list(command)))


# --- loading ---------------------------------------------------------------------------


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
        from sim.plugins import import_file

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


# --- actuation -------------------------------------------------------------------------


class Torque:
    """The stepping loop's controller for a torque law: its command is ``data.ctrl``.

    One value per actuator, in actuator order (exercises 2 and 3).

    Args:
        model: the compiled model.
        law: the law under test (the contract above).
    """

    def __init__(self, model: mujoco.MjModel, law: Any):
        self.law = law
        self.command_size = int(model.nu)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Reset the law (t = 0, after mj_forward)."""
        try:
            self.law.reset(model, data)
        except Exception as exc:
            raise law_raised(exc, self.law) from exc

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """Write the law's command into ``data.ctrl``; return it."""
        try:
            command = self.law(model, data)
        except Exception as exc:
            raise law_raised(exc, self.law) from exc
        try:
            sized = len(command) == self.command_size
        except TypeError:
            sized = False
        if not sized:
            check_command(self.law, command, self.command_size)
        try:
            data.ctrl[:] = command
        except (TypeError, ValueError):
            raise LawError(f"expected {self.command_size} numbers",
                           where=source_of(self.law), returned=_describe(command)) from None
        return command
