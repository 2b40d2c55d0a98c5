"""The package's data: the MJCF models, the built-in scenarios, the example submissions.

They ship inside the wheel and are read through :mod:`importlib.resources`, so the
testbed runs the same from a checkout, an editable install or a plain ``pip install``:
no code reads a path relative to the repository. ::

    from sim import resources

    resources.path("mjcf", "pr_segment.xml")   # a Path to the packaged model
    resources.scenarios()                      # the folder of built-in scenarios

Layout::

    mjcf/          the robots' MJCF files (pr_segment.xml)
    scenarios/     the built-in scenarios (``testbed check`` with no folder)
      sweeps/      the sweep scenarios (``testbed sweep``)
    submissions/   example student laws for ``testbed grade`` (correct.py, a wrong one)
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.resources
from pathlib import Path

# A package imported from a zip has no folder to point at: importlib.resources.as_file
# extracts it to a temporary one, removed when the interpreter exits.
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


def root() -> Path:
    """The folder of the package's data (a real folder, extracted if the package is zipped)."""
    here = importlib.resources.files(__name__)
    if isinstance(here, Path):
        return here
    return _extracted.enter_context(importlib.resources.as_file(here))  # pragma: no cover


def path(*parts: str) -> Path:
    """A file or folder of the package's data, e.g. ``path("mjcf", "pr_segment.xml")``."""
    return root().joinpath(*parts)


def scenarios() -> Path:
    """The folder of the built-in scenarios (with ``sweeps/`` inside)."""
    return path("scenarios")


def submissions() -> Path:
    """The folder of the example submissions (``correct.py``, ``forgot_velocity_term.py``)."""
    return path("submissions")
