"""The progress bar of ``testbed sweep`` (tqdm): episodes done, episodes per second, ETA.

It is shown on stderr only when both stdout and stderr are terminals; with ``--json``
or output to a pipe or file, nothing is written to stderr.
"""

from __future__ import annotations

import shutil
import sys
from typing import IO, Any


class Bar:
    """A bar over ``total`` episodes, or nothing when ``enabled`` is False."""

    def __init__(self, total: int, *, enabled: bool, stream: IO[str] | None = None):
        self._bar: Any = None
        if enabled:
            from tqdm import tqdm

            # A terminal that reports no width (0 columns) gets 80.
            width = shutil.get_terminal_size((80, 20)).columns
            self._bar = tqdm(total=total, unit="episode", file=stream or sys.stderr,
                             ncols=width, smoothing=0.1,
                             bar_format="{l_bar}{bar}| {n:.0f}/{total} [{elapsed}<{remaining}, "
                                        "{rate_fmt}]")

    def __call__(self, done: float) -> None:
        """``done`` more episodes finished (a fraction on the batched path)."""
        if self._bar is not None:
            self._bar.update(done)

    def close(self) -> None:
        """End the bar's line."""
        if self._bar is not None:
            self._bar.close()


def wanted(json_output: bool) -> bool:
    """A bar is shown: no --json, and stdout and stderr are terminals."""
    return not json_output and sys.stdout.isatty() and sys.stderr.isatty()
