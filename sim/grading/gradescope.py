"""Gradescope's autograder ``results.json`` of a grade."""

from __future__ import annotations

import json
from typing import Any

from sim.grading.grade import Grade
from sim.grading.outputs import worst_variant


def gradescope(g: Grade) -> dict[str, Any]:
    """Gradescope's results.json of a grade.

    One test per check (visible), and one per variant: the scenario's visible, the hidden
    ones' (with their data) after_published.
    """
    total = len(g.variants)
    tests: list[dict[str, Any]] = []
    for name in g.check_names:
        good = round(g.pass_rate(name) * total)
        worst = worst_variant(g, name)
        text = f"passed on {good} of {total} variants"
        if worst is not None:
            text += f"; worst: variant {worst.index}"
            if worst.reason is not None:
                text += f" ({worst.reason})"
        tests.append({"name": name, "score": float(good), "max_score": float(total),
                      "status": "passed" if good == total else "failed", "output": text,
                      "visibility": "visible"})
    for v in g.variants:
        what = "passed" if v.passed else (v.reason or f"failed {', '.join(v.failed_checks)}")
        tests.append({"name": f"variant {v.index}" + (" (the scenario)" if v.index == 0 else ""),
                      "score": float(v.passed), "max_score": 1.0,
                      "status": "passed" if v.passed else "failed",
                      "output": f"{what}\ndata: {json.dumps(v.data)}",
                      "visibility": "visible" if v.index == 0 else "after_published"})
    return {"score": g.score * total, "max_score": float(total),
            "output": f"{sum(v.passed for v in g.variants)} of {total} variants passed "
                      f"(the scenario and {g.n} hidden ones)",
            "visibility": "visible", "execution_time": round(g.wall_time), "tests": tests}
