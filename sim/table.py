"""The verdict of one run, as ``testbed run`` prints it (and ``Result.table()``).

The failing checks come first, then the others in the exercise's order. Beside the
values each row has its unit and what the check measures (its note). Under the table,
for a run that failed, the diagnosis (sim.diagnosis): which term of the exam's law the
law's commands differ by. It is advice and changes no verdict.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sim.checks import check_cells
from sim.diagnosis import diagnosis_lines

# The columns of the verdict table: check_cells' (sim.checks.CHECK_COLUMNS) with the
# verdict next to the name, and the unit and what is measured at the end.
VERDICT_COLUMNS = ["check", "pass", "kind", "analytic", "simulated", "error", "tol", "margin",
                   "unit", "measures"]


def _fmt(x: Any) -> str:
    a = np.asarray(x, dtype=float) if x is not None else np.asarray(np.nan)
    if a.ndim == 0:
        return f"{float(a):.6g}"
    if a.ndim == 1:
        return "[" + ", ".join(f"{v:.5g}" for v in a) + "]"
    return "[" + ", ".join(_fmt(row) for row in a) + "]"


def failing_first(checks: Sequence[Any]) -> list[Any]:
    """The checks (Check or JSON objects) with the failed ones first, each group in order."""
    def passed(c: Any) -> bool:
        return bool(c["passed"] if isinstance(c, dict) else c.passed)

    return [c for c in checks if not passed(c)] + [c for c in checks if passed(c)]


def verdict_cells(c: Any) -> list[str]:
    """The VERDICT_COLUMNS of one check (a sim.checks.Check or its JSON object)."""
    d = c if isinstance(c, dict) else c.as_dict()
    name, kind, analytic, simulated, error, tol, margin, verdict = check_cells(d)
    return [name, verdict, kind, analytic, simulated, error, tol, margin,
            d.get("unit") or "-", d.get("note", "")]


def check_lines(checks: Any) -> list[str]:
    """Checks (sim.checks.Check or their JSON objects) as aligned table lines, header first.

    Failing checks first. A comparison shows its tolerance; a bound shows the bound as the
    analytic side (``<= 0.01``) and the margin left inside it (negative: how far past it).
    """
    rows = [tuple(VERDICT_COLUMNS), *(tuple(verdict_cells(c)) for c in failing_first(checks))]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


def format_table(result: Any) -> str:
    """One result's verdict: its head, the checks table, the metrics and the diagnosis."""
    s = result.scenario
    verdict = "passed" if result.passed else "FAILED"
    expected = s.expected_failures
    if expected and result.failure is None:
        why = "it runs a printed formula the errata show wrong; " if s.errata else ""
        verdict += (" as expected" if result.as_expected else ", NOT as expected") + \
            f" ({why}expected to fail: {', '.join(expected)})"
    head = f"{s.name}: {verdict}"
    if s.description:
        head += f"\n  {s.description.strip()}"
    law = getattr(result, "law", "")
    if law:
        head += f"\n  law: {law}"
    dropped = getattr(result, "dropped", [])
    if dropped:
        head += (f"\n  design: own: the exam's design checks are not applied "
                 f"({', '.join(dropped)})")
    diagnosis = getattr(result, "diagnosis", None)
    advice = diagnosis.lines() if diagnosis is not None else []
    n = result.trajectory.n_steps
    if result.failure is not None:
        # A diverged run has no checks: say what failed and how far it got.
        return "\n".join([head, f"  {result.failure['message']}",
                          f"  no checks: the run stopped after {n} step(s) of "
                          f"{s.n_steps}; what was run is in the recording", *advice])
    if result.interrupted:
        return "\n".join([f"{s.name}: INTERRUPTED at t = {result.trajectory.t[-1]:.6g} s",
                          f"  no checks: the run stopped after {n} step(s) of {s.n_steps}; "
                          "what was run is in the recording"])
    lines = check_lines(result.checks)
    metrics = "  ".join(f"{k}={_fmt(v)}" for k, v in result.metrics.items())
    return "\n".join([head, *lines, *(["metrics: " + metrics] if metrics else []), *advice])


__all__ = ["VERDICT_COLUMNS", "check_lines", "diagnosis_lines", "failing_first", "format_table",
           "verdict_cells"]
