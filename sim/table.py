"""The table of one run's checks, as ``testbed run`` prints it (and ``Result.table()``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.checks import CHECK_COLUMNS, check_cells


def _fmt(x: Any) -> str:
    a = np.asarray(x, dtype=float) if x is not None else np.asarray(np.nan)
    if a.ndim == 0:
        return f"{float(a):.6g}"
    if a.ndim == 1:
        return "[" + ", ".join(f"{v:.5g}" for v in a) + "]"
    return "[" + ", ".join(_fmt(row) for row in a) + "]"


def check_lines(checks: Any) -> list[str]:
    """Checks (sim.checks.Check or their JSON objects) as aligned table lines, header first.

    A comparison shows its tolerance; a bound shows the bound as the analytic side (``<=
    0.01``) and the margin left inside it (negative: how far past it).
    """
    rows = [tuple(CHECK_COLUMNS), *(tuple(check_cells(c)) for c in checks)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


def format_table(result: Any) -> str:
    """The checks of one result as an aligned text table (sim.checks.CHECK_COLUMNS)."""
    lines = check_lines(result.checks)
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
    n = result.trajectory.n_steps
    if result.failure is not None:
        # A diverged run has no checks: say what failed and how far it got.
        return "\n".join([head, f"  {result.failure['message']}",
                          f"  no checks: the run stopped after {n} step(s) of "
                          f"{s.n_steps}; what was run is in the recording"])
    if result.interrupted:
        return "\n".join([f"{s.name}: INTERRUPTED at t = {result.trajectory.t[-1]:.6g} s",
                          f"  no checks: the run stopped after {n} step(s) of {s.n_steps}; "
                          "what was run is in the recording"])
    metrics = "  ".join(f"{k}={_fmt(v)}" for k, v in result.metrics.items())
    return "\n".join([head, *lines, *(["metrics: " + metrics] if metrics else [])])
