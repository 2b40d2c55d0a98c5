"""Reference curves: what a report plot draws beside a recorded series.

An Experiment may offer ``reference_curves(traj) -> list[Curve]``: the closed form a
recorded series should follow (the plan p_d(t), lambda = 0, the exam's law at the
recorded states) and, where a check bounds the whole series, that check's tolerance band
around it. The report (sim.report) draws each curve dashed on the figure of its series,
the band shaded and named by its check. Computed by the judge, never by the law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The series a curve can belong to, besides a probe signal's name.
SERIES = ("q", "command")


@dataclass(frozen=True)
class Curve:
    """One reference curve of a recorded series.

    Attributes:
        series: ``"q"`` (joint positions, the state's qpos columns), ``"command"`` (the
            law's command) or the name of a recorded signal (``"normal_force"``).
        label: legend text, in the exam's terms (``"p_d(t) of the plan"``).
        t: (k,) times [s].
        values: (k, m) values, one column per column of the series; NaN where the
            curve has no value for a column.
        band: half-width of the tolerance band around the curve (the series' unit), or
            None: no check bounds the whole series.
        check: the check whose tolerance the band is, or "".
    """

    series: str
    label: str
    t: np.ndarray
    values: np.ndarray
    band: float | None = None
    check: str = ""

    def __post_init__(self) -> None:
        t, v = np.asarray(self.t, float), np.asarray(self.values, float)
        if v.ndim == 1:
            v = v[:, None]
        if t.ndim != 1 or v.ndim != 2 or len(v) != len(t):
            raise ValueError(f"curve {self.label!r}: expected t (k,) and values (k, m), got "
                             f"{t.shape} and {v.shape}")
        if self.band is not None and not self.band >= 0:
            raise ValueError(f"curve {self.label!r}: expected a band >= 0, got {self.band}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", v)


def constant(series: str, label: str, t0: float, t1: float, value: float, *,
             band: float | None = None, check: str = "") -> Curve:
    """A constant reference (``lambda = 0``) over [t0, t1]."""
    return Curve(series, label, np.array([t0, t1]), np.full((2, 1), float(value)), band, check)
