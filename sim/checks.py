"""Checks: an analytic value beside the simulated one, with a tolerance and a verdict.

A check knows nothing of how either side was computed; it only compares and names. Two
shapes of check:

- a comparison (``compare``): ``|analytic - simulated| <= tol`` in every entry;
- a bound (``not_above``, ``at_least``, ``below``): the simulated value against a
  bound, shown as the analytic side; ``error`` is how far past the bound it went (0 when
  it holds) and ``margin`` how far inside it stayed.

Each check is of one kind (``KINDS``): a *requirement* of the task, which any correct law
meets; a closed form of the exam's own *design* (dropped for a law of another design,
``design: own``); a *model* fact, the exam's closed form of the robot against MuJoCo,
which no law changes; or the user's own *answer* (a scenario's ``answers:``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

Kind = Literal["requirement", "design", "model", "answer"]
KINDS: dict[str, str] = {
    "requirement": "what the task asks of any correct law",
    "design": "a closed form of the exam's own design (its plan, its choice of law)",
    "model": "the exam's closed form of the robot vs MuJoCo, whatever the law",
    "answer": "the user's own answer (answers:), vs the derivation or, for design: own, the run",
}
Relation = Literal["=", "<=", ">=", "<"]


@dataclass(frozen=True)
class Check:
    """One named comparison.

    Attributes:
        name: short identifier (``qdot_r_ii``, ``tau_0``...).
        analytic: the closed form's value (number or nested list), or the bound.
        simulated: what MuJoCo recorded (or a quantity of the recorded run).
        error: max ``|analytic - simulated|`` over all entries; for a bound, how far past it.
        tol: the absolute tolerance ``error`` must not exceed (0 for a bound).
        passed: error <= tol (False for any non-finite value).
        note: where the value comes from, or the errata id it shows.
        kind: "requirement", "design" or "model" (see KINDS).
        relation: "=" for a comparison; "<=", ">=" or "<" for a bound.
        margin: for a bound, how far inside it the value stayed (negative: outside);
            None for a comparison.
        unit: the unit of the values, error, tol and margin (``"m"``, ``"N, N m"`` per
            entry), "" if unstated.
    """

    name: str
    analytic: Any
    simulated: Any
    error: float
    tol: float
    passed: bool
    note: str = ""
    kind: Kind = "requirement"
    relation: Relation = "="
    margin: float | None = None
    unit: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "name": self.name,
            "kind": self.kind,
            "relation": self.relation,
            "analytic": self.analytic,
            "simulated": self.simulated,
            "error": self.error if math.isfinite(self.error) else None,
            "tol": self.tol,
            "margin": (self.margin if self.margin is None or math.isfinite(self.margin)
                       else None),
            "passed": self.passed,
            **({"note": self.note} if self.note else {}),
            **({"unit": self.unit} if self.unit else {}),
        }


def _plain(x: Any) -> Any:
    """Numbers and nested lists of plain floats, for printing and JSON."""
    a = np.asarray(x, dtype=float)
    return float(a) if a.ndim == 0 else a.tolist()


def compare(name: str, analytic: Any, simulated: Any, tol: float, *, note: str = "",
            kind: Kind = "requirement", unit: str = "") -> Check:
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
                 tol=float(tol), passed=bool(error <= tol), note=note, kind=kind, unit=unit)


def _bound(name: str, simulated: float, bound: float, relation: Relation, note: str,
           kind: Kind, unit: str = "") -> Check:
    s = float(simulated)
    b = float(bound)
    margin = (b - s) if relation in ("<=", "<") else (s - b)
    if not math.isfinite(s):
        margin = -math.inf
    holds = margin > 0.0 if relation == "<" else margin >= 0.0
    return Check(name=name, analytic=b, simulated=s, error=max(0.0, -margin), tol=0.0,
                 passed=bool(math.isfinite(s) and holds), note=note, kind=kind,
                 relation=relation, margin=margin, unit=unit)


def not_above(name: str, simulated: float, bound: float, *, note: str = "",
              kind: Kind = "requirement", unit: str = "") -> Check:
    """Check that a measured quantity is at most ``bound`` (shown as the analytic side)."""
    return _bound(name, simulated, bound, "<=", note, kind, unit)


def at_least(name: str, simulated: float, bound: float, *, note: str = "",
             kind: Kind = "requirement", unit: str = "") -> Check:
    """Check that a measured quantity is at least ``bound`` (e.g. a clearance margin)."""
    return _bound(name, simulated, bound, ">=", note, kind, unit)


def below(name: str, simulated: float, bound: float, *, note: str = "",
          kind: Kind = "requirement", unit: str = "") -> Check:
    """Check that a measured quantity is strictly below ``bound``."""
    return _bound(name, simulated, bound, "<", note, kind, unit)


# --- tables -------------------------------------------------------------------------


CHECK_COLUMNS = ["check", "kind", "analytic", "simulated", "error", "tol", "margin", "pass"]


def check_cells(c: Any) -> list[str]:
    """The CHECK_COLUMNS of one check (a sim.checks.Check or its JSON object).

    A bound shows its relation with the bound (``<= 0.01``), no tolerance, and its margin.
    """
    d = c if isinstance(c, dict) else c.as_dict()
    relation = d.get("relation", "=")
    bound = relation != "="
    err, margin = d.get("error"), d.get("margin")
    return [d["name"], d.get("kind", ""),
            (f"{relation} " if bound else "") + format_value(d.get("analytic")),
            format_value(d.get("simulated")), "inf" if err is None else f"{err:.3g}",
            "-" if bound else f"{d['tol']:.3g}",
            # format_value(None) is "-" as well: mutants of this condition are equivalent.
            "-" if margin is None and not bound else format_value(margin),  # pragma: no mutate
            "yes" if d["passed"] else "NO"]


def checks_markdown(checks: Sequence[Any]) -> str:
    """The checks as a markdown table (CHECK_COLUMNS)."""
    lines = ["| " + " | ".join(CHECK_COLUMNS) + " |", "|" + "---|" * len(CHECK_COLUMNS)]
    lines += ["| " + " | ".join(check_cells(c)) + " |" for c in checks]
    return "\n".join(lines)


def format_value(x: Any) -> str:
    """A number or nested list, compactly (5-6 significant digits)."""
    if x is None:
        return "-"
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return f"{float(a):.6g}"
    return "[" + ", ".join(format_value(v) for v in a) + "]"
