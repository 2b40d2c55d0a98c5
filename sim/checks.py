"""Checks: an analytic value beside the simulated one, with a tolerance and a verdict.

A check knows nothing of how either side was computed; it only compares and names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Check:
    """One named comparison.

    Attributes:
        name: short identifier (``qdot_r_ii``, ``tau_0``...).
        analytic: the closed form's value (number or nested list).
        simulated: what the simulation (or the controller run on MuJoCo) gave.
        error: max |analytic - simulated| over all entries.
        tol: the absolute tolerance ``error`` must not exceed.
        passed: error <= tol (False for any non-finite value).
        note: where the value comes from, or the errata id it shows.
    """

    name: str
    analytic: Any
    simulated: Any
    error: float
    tol: float
    passed: bool
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "name": self.name,
            "analytic": self.analytic,
            "simulated": self.simulated,
            "error": self.error if math.isfinite(self.error) else None,
            "tol": self.tol,
            "passed": self.passed,
            **({"note": self.note} if self.note else {}),
        }


def _plain(x: Any) -> Any:
    """Numbers and nested lists of plain floats, for printing and JSON."""
    a = np.asarray(x, dtype=float)
    return float(a) if a.ndim == 0 else a.tolist()


def compare(name: str, analytic: Any, simulated: Any, tol: float, *, note: str = "") -> Check:
    """Check that ``simulated`` equals ``analytic`` within ``tol`` in every entry.

    Raises:
        ValueError: the two sides have different shapes (a bug, not a failed check).
    """
    a = np.asarray(analytic, dtype=float)
    s = np.asarray(simulated, dtype=float)
    if a.shape != s.shape:
        raise ValueError(f"check {name}: analytic shape {a.shape} != simulated shape {s.shape}")
    diff = np.abs(a - s)
    error = float(diff.max()) if diff.size else 0.0
    if not (np.isfinite(a).all() and np.isfinite(s).all()):
        error = math.inf
    return Check(name=name, analytic=_plain(a), simulated=_plain(s), error=error,
                 tol=float(tol), passed=bool(error <= tol), note=note)


def at_most(name: str, simulated: float, limit: float, *, note: str = "") -> Check:
    """Check that a non-negative measured quantity is at most ``limit`` (analytic 0)."""
    return compare(name, 0.0, simulated, limit, note=note)


def not_above(name: str, simulated: float, bound: float, *, note: str = "") -> Check:
    """Check that a measured quantity does not exceed ``bound`` (shown as the analytic side).

    The error is how far above the bound it lies (0 when it holds).
    """
    s = float(simulated)
    excess = max(0.0, s - bound) if math.isfinite(s) else math.inf
    return Check(name=name, analytic=float(bound), simulated=s, error=excess, tol=0.0,
                 passed=bool(math.isfinite(s) and s <= bound), note=note)


def at_least(name: str, simulated: float, bound: float, *, note: str = "") -> Check:
    """Check that a measured quantity is at least ``bound`` (e.g. a clearance > 0).

    The error is how far below the bound it falls (0 when it holds).
    """
    s = float(simulated)
    shortfall = max(0.0, bound - s) if math.isfinite(s) else math.inf
    return Check(name=name, analytic=float(bound), simulated=s, error=shortfall, tol=0.0,
                 passed=bool(math.isfinite(s) and s >= bound), note=note)
