"""The errata of the exam's printed solution, one line each, for reports.

The full entries (printed form, correct form, how each shows) are in the project's
errata document; this table is what the testbed ships, so that a report can list each
erratum beside the scenarios whose ``errata:`` key names it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Erratum:
    """One error of the printed solution.

    Attributes:
        id: "E1" ... "E14" (the errata document), "T1", "T2" (found by the testbed).
        exercise: 1, 2 or 3.
        summary: the printed form against the correct one, in one line.
    """

    id: str
    exercise: int
    summary: str


ERRATA: tuple[Erratum, ...] = (
    Erratum("E1", 1, "eq. (3): J[0,1] is printed -s2; it is -s1"),
    Erratum("E2", 1, "||v_p||^2 cross term in qdot1 qdot3: l1 c3 + q2 s3, not l2 c3 + q3 s3"),
    Erratum("E3", 1, "eq. (8): grad H_obs has no factor 1/2"),
    Erratum("E4", 1, "H_obs and b are printed for P_obs rounded to 3 digits; the exact "
                     "P_obs = (0.1 + l1 sqrt 2, -0.1) changes their 4th digit"),
    Erratum("E5", 2, "the cubic's linear coefficient is T qdot0, not qdot0 (dq/dt = dq/dsigma / T)"),
    Erratum("E6", 2, "eq. (13): q_d = q0 + T qdot0 (sigma - sigma^2 + sigma^3/3)"),
    Erratum("E7", 2, "eq. (14): q_f = q0 + T qdot0 / 3 and qddot0 = -2 qdot0 / T"),
    Erratum("E8", 2, "eq. (15): u(t) = (2 qdot0 / T)(t/T - 1), not over T^2"),
    Erratum("E9", 2, "eq. (16): k = 2 |qdot0,i*| / (A_max,i* T), not a square root"),
    Erratum("E10", 3, "U2 = m2 g0 (q1 + d2 sin q2): d2 is missing"),
    Erratum("E11", 3, "F(q0): the printed value drops the minus sign of F's first entry"),
    Erratum("E12", 3, "M F: the printed bracket is the one of A-dot, not of F"),
    Erratum("E13", 3, "v = D qdot is not the path speed: v_d = (yA - yB) (dq2/ds) sdot_d"),
    Erratum("E14", 3, "the printed solution stops before giving tau(0); the testbed "
                      "computes it for the cubic on the path length (or on q2)"),
    # Found by the testbed, not in the errata document (tests/test_analytic_pr_segment.py).
    Erratum("T1", 3, "q0: the printed q1 = y_A - sqrt(1 - (x_A/L)^2) drops a factor L; "
                     "q1 = y_A - L sin q2 (right as printed only for L = 1)"),
    Erratum("T2", 3, "F^T M E Adot F: the printed scalar squares Adot's bracket where F's "
                     "bracket belongs (the testbed builds it from the matrices)"),
)

BY_ID: dict[str, Erratum] = {e.id: e for e in ERRATA}
