"""The judge's account of a law's failure: where in the law's source, and what it returned.

Each helper turns what a law did wrong (it raised, it returned something that is not its
command) into a sim.law.LawError naming the law's file and line.
"""

from __future__ import annotations

import inspect
import math
import traceback
from collections.abc import Sequence
from typing import Any

from sim.law import LawError


def describe(value: Any, limit: int = 200) -> str:
    """Repr of ``value``, cut at ``limit`` characters, for messages."""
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
                       where=source_of(law), returned=describe(command)) from None
    if n != size:
        raise LawError(f"expected {size} numbers, got {n}", where=source_of(law),
                       returned=describe(command))


def non_finite(law: Any, command: Sequence[float]) -> LawError:
    """The LawError of a command with a NaN or an infinity."""
    bad = [i for i, x in enumerate(command) if not math.isfinite(x)]
    return LawError(f"expected finite numbers, got a non-finite value at item {bad[0]}",
                    where=source_of(law), returned=describe(list(command)))
