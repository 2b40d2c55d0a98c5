"""What a sweep produced: the rows, the worst error and pass rate per check, the table file.

The results table has one row per episode (sim.sweep.episodes.Row) and the columns:

- ``index``, ``status`` (passed, failed, infeasible, error), ``redraws``, ``reason``;
- each drawn key under its own name (``params.B.0``), and what the exercise's default
  draws changed (``params.l1``, ...);
- ``check.<name>.error``, ``check.<name>.tol`` and ``check.<name>.passed`` per check;
  for a bound check also ``check.<name>.value`` (what was measured),
  ``check.<name>.margin`` (how far inside the bound; negative: past it) and
  ``check.<name>.bound`` (``"<= 0.01"``);
- ``metric.<name>`` per metric of the exercise.

It is written as Parquet (pyarrow) when pyarrow is installed, else as CSV, under a
temporary name and renamed, so a file of that name is always a whole table.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sim import atomic_files
from sim.sweep.episodes import ERROR, FAILED, INFEASIBLE, PASSED, Row

if TYPE_CHECKING:
    from sim.scenario import Scenario


@dataclass(frozen=True)
class Worst:
    """The worst episode of one check over the sweep.

    Attributes:
        name: the check's name.
        error: its largest error over the episodes.
        tol: its tolerance.
        episode: the episode with that error.
        n_failed: episodes where the check failed.
        n: episodes that ran the check.
        passed: no episode failed it.
        value: for a bound, the value measured in the episode of least margin (the
            worst), else None.
        margin: for a bound, the least margin over the episodes (negative: past it).
        bound: for a bound, ``"<= 0.01"``, else "".
        unit: the check's unit.
    """

    name: str
    error: float
    tol: float
    episode: int
    n_failed: int
    n: int
    passed: bool
    value: float | None = None
    margin: float | None = None
    bound: str = ""
    unit: str = ""

    @property
    def pass_rate(self) -> float:
        """Share of the episodes that passed this check."""
        return (self.n - self.n_failed) / self.n if self.n else float("nan")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        out = {"name": self.name, "error": _finite(self.error), "tol": self.tol,
               "episode": self.episode, "n_failed": self.n_failed,
               "pass_rate": _finite(self.pass_rate), "passed": self.passed}
        if self.bound:
            out.update(bound=self.bound, value=_finite_or_none(self.value),
                       margin=_finite_or_none(self.margin))
        if self.unit:
            out["unit"] = self.unit
        return out


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None else _finite(x)


def _cell(c: Any) -> tuple[float | None, float | None]:
    """(value, margin) of a check cell; None for a comparison (or an older 4-tuple)."""
    return (c[4], c[5]) if len(c) > 5 else (None, None)


def worst_of(rows: list[Row]) -> list[Worst]:
    """The worst error and pass count of each check over the rows that ran the checks.

    For a bound check the worst episode is the one of least margin, with its measured value.
    """
    ran = [r for r in rows if r.checks]
    if not ran:
        return []
    out = []
    for i, first in enumerate(ran[0].checks):
        name, tol = first[0], first[2]
        errors = np.array([r.checks[i][1] for r in ran])
        failed = sum(not r.checks[i][3] for r in ran)
        cells = [_cell(r.checks[i]) for r in ran]
        margins = np.array([np.nan if m is None else m for _, m in cells], dtype=float)
        bound = first[6] if len(first) > 6 else ""
        if bound and not np.isnan(margins).all():
            e = int(np.nanargmin(margins))
            value, margin = cells[e]
        else:
            e = int(np.argmax(np.nan_to_num(errors, nan=np.inf)))
            value = margin = None
        out.append(Worst(name=name, error=float(errors[e]), tol=tol, episode=ran[e].index,
                         n_failed=failed, n=len(ran), passed=failed == 0, value=value,
                         margin=margin, bound=bound,
                         unit=first[7] if len(first) > 7 else ""))
    return out


def check_columns() -> list[str]:
    """The columns of the checks' table, ``testbed sweep``'s and its page's."""
    return ["check", "worst error", "tol", "bound", "worst value", "least margin", "unit",
            "episode", "failed", "pass rate", "pass"]


def check_row(w: Worst) -> list[str]:
    """One check's cells (check_columns): a bound's measured value and margin, too."""
    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.4g}"

    return [w.name, f"{w.error:.3g}", "-" if w.bound else f"{w.tol:.3g}", w.bound or "-",
            num(w.value), num(w.margin), w.unit or "-", str(w.episode), f"{w.n_failed}/{w.n}",
            f"{100 * w.pass_rate:.1f} %", "yes" if w.passed else "NO"]


@dataclass
class SweepResult:
    """A sweep's rows and what they add up to.

    Attributes:
        scenario: the swept scenario.
        seed: the sweep's seed.
        n: episodes asked for.
        rows: the finished episodes' rows, by index (fewer than n when interrupted).
        keys: the drawn keys of the sweep section (the map's candidates).
        nominal: key -> the scenario's own value.
        law: the law under test.
        backend: how the episodes ran (``batched``, ``serial``, ``pool``, ``ray``).
        workers: processes (or Ray CPUs) that ran them.
        wall_time: seconds spent drawing and running [s].
        interrupted: Ctrl-C stopped the sweep.
        table: the results table's file, once written.
    """

    scenario: Scenario
    seed: int
    n: int
    rows: list[Row]
    keys: tuple[str, ...] = ()
    nominal: dict[str, Any] = field(default_factory=dict)
    law: str = ""
    backend: str = ""
    workers: int = 1
    wall_time: float = 0.0
    interrupted: bool = False
    table: Path | None = None

    @property
    def worst(self) -> list[Worst]:
        """One Worst per check, in the exercise's order."""
        return worst_of(self.rows)

    def count(self, status: str) -> int:
        """Rows of a status."""
        return sum(r.status == status for r in self.rows)

    @property
    def redraws(self) -> int:
        """Infeasible draws refused and drawn again, over all episodes."""
        return sum(r.redraws for r in self.rows if r.status != INFEASIBLE)

    @property
    def pass_rate(self) -> float:
        """Share of the episodes that ran where every check passed."""
        ran = self.count(PASSED) + self.count(FAILED) + self.count(ERROR)
        return self.count(PASSED) / ran if ran else float("nan")

    @property
    def passed(self) -> bool:
        """Every episode that ran passed every check (infeasible ones are counted apart)."""
        return all(r.status in (PASSED, INFEASIBLE) for r in self.rows) and any(
            r.status == PASSED for r in self.rows)

    @property
    def failed_runs(self) -> bool:
        """Some episode's simulation or law failed."""
        return self.count(ERROR) > 0

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``testbed sweep --json``."""
        return {"scenario": self.scenario.name, "law": self.law, "episodes": len(self.rows),
                "requested": self.n, "seed": self.seed, "passed": self.passed,
                "pass_rate": _finite(self.pass_rate), "wall_time": self.wall_time,
                "backend": self.backend, "workers": self.workers,
                "redraws": self.redraws, "infeasible": self.count(INFEASIBLE),
                "failed_runs": self.count(ERROR), "interrupted": self.interrupted,
                "keys": list(self.keys), "nominal": self.nominal,
                "checks": [w.as_dict() for w in self.worst],
                "table": None if self.table is None else str(self.table)}


def format_table(result: SweepResult) -> str:
    """The worst error and pass rate of each check as an aligned text table.

    A bound check shows its bound, the value measured in its worst episode (least margin)
    and that margin (negative: past the bound), not only its error.
    """
    n = len(result.rows)
    rows = [tuple(check_columns()), *(tuple(check_row(w)) for w in result.worst)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(wd) for c, wd in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * wd for wd in widths))
    verdict = "passed" if result.passed else "FAILED"
    head = (f"{result.scenario.name}: sweep of {n} episodes (seed {result.seed}) "
            f"{verdict} in {result.wall_time:.1f} s ({result.backend}, {result.workers} "
            f"worker{'s' if result.workers != 1 else ''})")
    rate = result.pass_rate
    tail = [f"every check passed in {result.count(PASSED)} of "
            f"{n - result.count(INFEASIBLE)} episodes"
            + (f" ({100 * rate:.1f} %)" if math.isfinite(rate) else "")
            + f"; {result.redraws} infeasible draws drawn again"
            + (f"; {result.count(INFEASIBLE)} episodes infeasible" if result.count(INFEASIBLE)
               else "")
            + (f"; {result.count(ERROR)} runs failed" if result.count(ERROR) else "")]
    return "\n".join([head, *lines, *tail])


# --- the table file --------------------------------------------------------------------


def columns(rows: list[Row]) -> dict[str, list[Any]]:
    """The results table as columns (a missing cell is None)."""
    keys: dict[str, None] = {}
    checks: dict[str, None] = {}
    metrics: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r.values))
        checks.update(dict.fromkeys(c[0] for c in r.checks))
        metrics.update(dict.fromkeys(r.metrics))
    cols: dict[str, list[Any]] = {"index": [r.index for r in rows],
                                  "status": [r.status for r in rows],
                                  "redraws": [r.redraws for r in rows],
                                  "reason": [r.reason for r in rows]}
    for k in keys:
        cols[k] = [r.values.get(k) for r in rows]
    for name in checks:
        cells = [{c[0]: c for c in r.checks}.get(name) for r in rows]
        cols[f"check.{name}.error"] = [None if c is None else c[1] for c in cells]
        cols[f"check.{name}.tol"] = [None if c is None else c[2] for c in cells]
        cols[f"check.{name}.passed"] = [None if c is None else c[3] for c in cells]
        if any(c is not None and len(c) > 6 and c[6] for c in cells):  # a bound
            cols[f"check.{name}.value"] = [None if c is None else _cell(c)[0] for c in cells]
            cols[f"check.{name}.margin"] = [None if c is None else _cell(c)[1] for c in cells]
            cols[f"check.{name}.bound"] = [None if c is None else c[6] for c in cells]
    for name in metrics:
        cols[f"metric.{name}"] = [r.metrics.get(name) for r in rows]
    return cols


def _typed(values: list[Any]) -> list[Any]:
    """One type per column: whole numbers, booleans, numbers as floats, else strings."""
    present = [v for v in values if v is not None]
    if all(isinstance(v, bool) for v in present) or all(
            isinstance(v, int) and not isinstance(v, bool) for v in present):
        return values
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return [None if v is None else float(v) for v in values]
    return [None if v is None else str(v) for v in values]


def have_pyarrow() -> bool:
    """Whether pyarrow can be imported (Parquet); else the table is CSV."""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def table_path(logs: Path, name: str) -> Path:
    """``logs/<name>.sweep.parquet``, or ``.csv`` without pyarrow."""
    return logs / f"{name}.sweep.{'parquet' if have_pyarrow() else 'csv'}"


def write_table(rows: list[Row], path: Path) -> Path:
    """Write the rows at ``path`` (Parquet or CSV by its suffix), atomically."""
    cols = {k: _typed(v) for k, v in columns(rows).items()}
    with atomic_files.replacing(path) as tmp:
        if path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.table(cols), tmp)
        else:
            with tmp.open("w", newline="", encoding="utf-8") as f:
                out = csv.writer(f)
                out.writerow(cols)
                out.writerows(zip(*cols.values(), strict=True))
    return path


def read_table(path: Path) -> dict[str, list[Any]]:
    """The columns of a table written by ``write_table`` (CSV cells come back as text)."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pydict()
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    return {name: [r[i] for r in rows[1:]] for i, name in enumerate(rows[0])}
