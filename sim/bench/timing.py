"""The bench's shared measures: a figure and its target, interleaved timings, the machine."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np


@dataclass(frozen=True)
class Figure:
    """One measured figure and its target.

    Attributes:
        name: identifier (``closed_loop_ratio_ex1``...).
        value: the measurement.
        target: the bound it should meet; None for a reference (the peer's figure).
        unit: what value is in ("x" for ratios).
        better: "lower" or "higher".
        detail: how it was measured (the two timings).
        floor: the best value any implementation can reach, in the figure's unit (1 for
            a ratio over its physics floor: no law, no recording costs nothing); None
            where there is none.
    """

    name: str
    value: float
    target: float | None
    unit: str
    better: str = "lower"
    detail: str = ""
    floor: float | None = None

    @property
    def met(self) -> bool:
        """Whether the target is met (a reference has none: True)."""
        if self.target is None:
            return True
        return self.value <= self.target if self.better == "lower" else self.value >= self.target

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "value": self.value, "floor": self.floor,
                "target": self.target, "unit": self.unit, "better": self.better,
                "met": self.met, "detail": self.detail}


def interleaved_rounds(fns: dict[str, Callable[[], object]], rounds: int) -> dict[str, list[float]]:
    """Wall times [s] of each callable in each of ``rounds`` interleaved rounds."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return times


def interleaved(fns: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Median wall time [s] of each callable over ``rounds`` interleaved rounds."""
    return {k: statistics.median(v) for k, v in interleaved_rounds(fns, rounds).items()}


def per_round(times: dict[str, list[float]], of: Callable[..., float], *names: str) -> list[float]:
    """``of(t_a, t_b, ...)`` of each round, from the named timings of that round."""
    return [of(*row) for row in zip(*(times[n] for n in names), strict=True)]


def paired_median(times: dict[str, list[float]], of: Callable[..., float], *names: str) -> float:
    """Median over rounds of ``of(t_a, t_b, ...)``, the named timings of one round each.

    A figure made of two timings (a difference, a ratio) is taken round by round, from
    timings a few hundred milliseconds apart, so that a slow spell of a shared machine
    moves both: steadier than the figure of the two medians.
    """
    return statistics.median(per_round(times, of, *names))


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    return {"machine": platform.machine(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "loadavg": loadavg()}


def loadavg() -> str:
    """The 1, 5 and 15 minute load averages: the figures move with the other jobs' load."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())
