"""``testbed sweep``: one scenario over many episodes, drawn from distributions of its keys.

Where each part lives:

- ``episodes``: one episode, drawn from (seed, index), run, made a row;
- ``backends``: where the episodes run (this process, a process pool, Ray, batched:
  sim.batched, its summaries-only mode where the exercise's batched form allows);
- ``run``: ``sweep()``, which ties them together;
- ``results``: the rows, the worst error and pass rate per check, the table file;
- ``maps``: the robustness map over two swept keys, and the sweep's HTML page;
- ``progress``: the progress bar on a terminal;
- ``sweep_cli``: the ``testbed sweep`` command.

The names below are imported on first use, so that loading a scenario (which checks a
sweep section's forms) loads neither MuJoCo nor the backends.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "sweep": "sim.sweep.run",
    "episodes_of": "sim.sweep.run",
    "SweepResult": "sim.sweep.results",
    "Worst": "sim.sweep.results",
    "format_table": "sim.sweep.results",
}
__all__ = sorted(k for k in _EXPORTS if not k.startswith("_"))


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'sim.sweep' has no attribute {name!r}")
