"""Whether a run's recorded trajectory fits in memory, decided before any step.

A run keeps every step in memory (sim.loop.Trajectory), so its size is known from the
step count and the row widths alone (sim.loop.trajectory_bytes). A run that needs more
than the memory available now is refused as bad input, naming the key that made it so
long, instead of failing in numpy's allocation (or in the middle of the run).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from sim.errors import ScenarioError
from sim.loop import trajectory_bytes

if TYPE_CHECKING:
    from sim.scenario import Scenario

MEMINFO = Path("/proc/meminfo")
# The finest timestep of the shipped scenarios [s]: a run too long at this step is too
# long by its duration; one that fits at it is too long by its timestep.
FINE_TIMESTEP = 1e-4
_UNITS = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")


def available_bytes(meminfo: Path = MEMINFO) -> int:
    """Memory available for new allocations [bytes] without swapping.

    Linux's estimate ``MemAvailable`` of /proc/meminfo; where there is none, the free
    physical pages (os.sysconf), and where that is unknown too, the physical memory.
    """
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024  # the file's unit is kB (KiB)
    except (OSError, ValueError, IndexError):
        pass
    page = os.sysconf("SC_PAGE_SIZE")
    for name in ("SC_AVPHYS_PAGES", "SC_PHYS_PAGES"):
        try:
            pages = os.sysconf(name)
        except (ValueError, OSError):
            continue
        if pages > 0:
            return int(pages) * int(page)
    raise OSError("cannot tell the memory available (no /proc/meminfo, no sysconf pages)")


def format_bytes(n: float) -> str:
    """``n`` bytes with a binary unit, 3 significant digits: '745 GiB'."""
    x = float(n)
    for unit in _UNITS:
        if abs(x) < 1024 or unit == _UNITS[-1]:
            return f"{x:.3g} {unit}"
        x /= 1024
    raise AssertionError("unreachable")


def check_fits(scenario: Scenario, n_steps: int, widths: Mapping[str, int] | Sequence[int], *,
               available: int | None = None) -> int:
    """Raise ScenarioError if the run's trajectory needs more than the memory available.

    Args:
        scenario: the scenario (its ``source``, ``duration`` [s], ``timestep`` [s]).
        n_steps: physics steps of the run.
        widths: floats per step of each recorded array (sim.loop.row_widths).
        available: bytes available (default: ``available_bytes()``).

    Returns:
        The bytes the trajectory needs.
    """
    need = trajectory_bytes(n_steps, widths)
    have = available_bytes() if available is None else int(available)
    if need <= have:
        return need
    at_fine = trajectory_bytes(round(scenario.duration / FINE_TIMESTEP), widths)
    key = "timestep" if scenario.timestep < FINE_TIMESTEP and at_fine <= have else "duration"
    raise ScenarioError(
        f"expected a run that fits in memory: {n_steps:.3g} steps (duration "
        f"{scenario.duration:g} s / timestep {scenario.timestep:g} s) need "
        f"{format_bytes(need)}, {format_bytes(have)} available", source=scenario.source, key=key)
