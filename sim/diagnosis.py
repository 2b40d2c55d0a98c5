"""Why a law failed, in the exam's terms: its commands fitted over the terms of the exam's law.

An exercise declares, per controller type, the exam's law split into its terms as
printed (errata applied), a :class:`Reference` in its ``Exercise`` record, and its
Experiment evaluates them at recorded states from the judge's own closed forms
(``Experiment.terms(traj, rows)``; never the law's code). At the control steps of a
run, the residual r = (recorded command) - (sum of the law's terms) is fitted by least
squares as sum_i c_i term_i. A coefficient reads:

- c = -1: the term is missing;
- c = -2: its sign is flipped;
- c = k - 1: it has an extra factor k;
- for a *known mistake* (a term that is not in the law, e.g. the unweighted
  pseudoinverse J# in place of J_M#): c = 1, the law has it.

The fit is advice beside the verdict: it never changes a check. Where it explains
little of the residual it says so and names no term; with ``design: own`` no
comparison with the exam's law is made.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

if TYPE_CHECKING:
    from sim.loop import Trajectory
    from sim.registry import Experiment
    from sim.scenario import Scenario

# States the fit uses at most: evenly spaced control steps (the fit is a few columns; 400
# states pin each coefficient to rounding, and a long run costs no more than a short one).
MAX_STATES = 400
# Terms with |c| above this are named [1].
MIN_COEFFICIENT = 0.05
# The fit names terms only when it explains at least this fraction of the residual [1]: a
# law with one wrong term leaves rounding (1 - 1e-12); a blend of look-alike columns that
# fits a mistake of another kind leaves more (the printed law (25) over three of its
# columns, 1 - 9e-4, before its own known mistake was declared).
MIN_EXPLAINED = 0.9999
# A residual below this fraction of the command is no difference at all [1].
MATCH = 1e-6
# Up to this many terms, every subset is tried for the sparsest fit (2^10 small solves).
MAX_SUBSET_COLUMNS = 10
# A sparser fit is as good as the full one when what it leaves unexplained is at most
# SPARSE_SLACK times the full fit's, or below SPARSE_FLOOR (rounding) [1].
SPARSE_SLACK = 10.0
SPARSE_FLOOR = 1e-9
# How near a coefficient must be to -1, -2 (or +1 for a known mistake) to read as one [1].
READ_TOL = 0.05


@dataclass(frozen=True)
class Term:
    """One term of the exam's law (or a known mistake), as it appears in the equation.

    Attributes:
        id: its identifier, from the exam's symbols (``ME_Adot_qdot``).
        symbol: the term as printed, with its sign (``-M E Adot qdot``).
        mistake: empty for a term of the law; for a known mistake (not a term of the
            law, but what a law often has instead), what it stands for.
        replaces: the id of the law's term a known mistake stands in for, or "".
    """

    id: str
    symbol: str
    mistake: str = ""
    replaces: str = ""


@dataclass(frozen=True)
class Reference:
    """The exam's law of one controller type, as the terms the diagnosis fits.

    Attributes:
        equation: where it is printed, ``"(25)"``.
        terms: the law's terms (their sum is the law) and any known mistakes.
    """

    equation: str
    terms: tuple[Term, ...]

    def __post_init__(self) -> None:
        ids = [t.id for t in self.terms]
        if len(set(ids)) != len(ids):
            raise ValueError(f"reference {self.equation}: term ids repeat: {ids}")
        law = {t.id for t in self.terms if not t.mistake}
        if not law:
            raise ValueError(f"reference {self.equation}: expected at least one term of the law")
        for t in self.terms:
            if t.replaces and t.replaces not in law:
                raise ValueError(f"reference {self.equation}: term {t.id} replaces "
                                 f"{t.replaces!r}, which is not a term of the law")


@dataclass(frozen=True)
class Finding:
    """One term the fit names: its coefficient and the sentence that reads it."""

    id: str
    symbol: str
    coefficient: float
    message: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"id": self.id, "symbol": self.symbol, "coefficient": self.coefficient,
                "message": self.message}


@dataclass(frozen=True)
class Diagnosis:
    """What the fit says of a failing run.

    Attributes:
        reference: the equation compared with (``"(25)"``), "" if none.
        explained: the fraction of the residual the fit explains, or None when no fit
            was made (design: own, nothing recorded, no terms declared).
        terms: the terms named, in the reference's order.
        message: one sentence summing it up.
        states: how many recorded states the fit used.
    """

    reference: str
    explained: float | None
    terms: tuple[Finding, ...]
    message: str
    states: int = 0

    def as_dict(self) -> dict[str, Any]:
        """The ``diagnosis`` object of ``testbed run --json``."""
        return {"reference": self.reference, "explained": self.explained,
                "terms": [f.as_dict() for f in self.terms], "message": self.message,
                "states": self.states}

    def lines(self) -> list[str]:
        """The diagnosis as the lines printed under the table."""
        return diagnosis_lines(self.as_dict())


def diagnosis_lines(d: Mapping[str, Any] | None) -> list[str]:
    """The lines of a diagnosis (a Diagnosis's JSON object), for the terminal and the report."""
    if not d:
        return []
    out = [f"diagnosis (advice, not a check): {d['message']}"]
    out += [f"  - {t['id']}: {t['message']}" for t in d.get("terms", ())]
    return out


# --- reading a coefficient ----------------------------------------------------------


def _near(c: float, target: float) -> bool:
    return abs(c - target) <= READ_TOL * abs(target)


def _negated(symbol: str) -> str:
    """``-M E Adot qdot`` -> ``+M E Adot qdot``; ``g(q)`` -> ``-g(q)``."""
    s = symbol.strip()
    if s.startswith("-"):
        return "+" + s[1:].lstrip()
    return "-" + (s[1:].lstrip() if s.startswith("+") else s)


def read_coefficient(term: Term, c: float, equation: str, *,
                     replaced_by: Term | None = None,
                     factors: Sequence[tuple[float, str]] = ()) -> str:
    """The sentence reading coefficient ``c`` of ``term`` in the terms of ``equation``.

    ``factors``: known extra factors of the term (value, what it means: ``1/T: u as
    printed``); an extra factor k within READ_TOL of one is named by it.
    """
    if term.mistake:
        if _near(c, 1.0):
            return f"the law has {term.symbol}: {term.mistake} (coefficient {c:+.3g})"
        return f"the law has {c:.3g} ({term.symbol}): {term.mistake} (coefficient {c:+.3g})"
    if replaced_by is not None and _near(c, -1.0):
        return (f"the term {term.symbol} of {equation} is replaced by {replaced_by.symbol}: "
                f"{replaced_by.mistake} (coefficient {c:+.3g})")
    if _near(c, -1.0):
        return f"the term {term.symbol} of {equation} is missing (coefficient {c:+.3g})"
    if _near(c, -2.0):
        return (f"the term {term.symbol} of {equation} has its sign flipped: the law has "
                f"{_negated(term.symbol)} (coefficient {c:+.3g})")
    k = 1.0 + c
    known = next((meaning for value, meaning in factors if _near(k, value)), "")
    return (f"the term {term.symbol} of {equation} has an extra factor {k:.3g}"
            + (f" = {known}" if known else "") + f": the law has {k:.3g} ({term.symbol}) "
            f"(coefficient {c:+.3g} = k - 1)")


# --- the fit ------------------------------------------------------------------------


def law_command(reference: Reference, columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """The exam's law at the states of ``columns``: the sum of its terms (no known mistake)."""
    law = [np.asarray(columns[t.id], float) for t in reference.terms if not t.mistake]
    return np.sum(law, axis=0)


def fit(reference: Reference, command: np.ndarray, columns: Mapping[str, np.ndarray], *,
        factors: Mapping[str, Sequence[tuple[float, str]]] | None = None) -> Diagnosis:
    """Fit ``command - sum(law terms)`` over the reference's terms at the same states.

    Args:
        reference: the terms declared by the exercise.
        command: (n, m) the law's recorded commands at n states.
        columns: term id -> (n, m) its value at those states.
        factors: term id -> known extra factors (value, meaning), for the sentences.

    Raises:
        ValueError: ``columns`` lacks a declared term or has another, or a shape differs
            (a bug of the exercise, not of the law).
    """
    eq = reference.equation
    command = np.asarray(command, float)
    ids = [t.id for t in reference.terms]
    if set(columns) != set(ids):
        raise ValueError(f"reference {eq}: expected the terms {sorted(ids)}, got "
                         f"{sorted(columns)}")
    cols = {k: np.asarray(v, float) for k, v in columns.items()}
    for k, v in cols.items():
        if v.shape != command.shape:
            raise ValueError(f"reference {eq}: term {k} has shape {v.shape}, the commands "
                             f"{command.shape}")
    n = len(command)
    law = law_command(reference, cols)
    residual = command - law
    if not (np.isfinite(command).all() and np.isfinite(law).all()):
        keep = np.isfinite(command).all(axis=1) & np.isfinite(law).all(axis=1)
        for v in cols.values():
            keep &= np.isfinite(v).all(axis=1)
        return fit(reference, command[keep], {k: v[keep] for k, v in cols.items()},
                   factors=factors) \
            if keep.any() else Diagnosis(eq, None, (), "no recorded state has finite "
                                         "commands and terms to compare", 0)
    # Each command entry in its own unit: scaled by its size over the run.
    scale = np.sqrt(np.mean(np.maximum(law**2, command**2), axis=0))
    scale[~(scale > 0)] = 1.0
    y = (residual / scale).ravel()
    size = float(np.linalg.norm(np.maximum(np.abs(law), np.abs(command)) / scale))
    if float(np.linalg.norm(y)) <= MATCH * max(size, 1e-300):
        return Diagnosis(eq, 1.0, (), f"the law's commands equal {eq} at the {n} states "
                         f"compared (to {MATCH:g} relative): the failure is not in its terms",
                         n)
    X = np.stack([(cols[i] / scale).ravel() for i in ids], axis=1)
    coef, explained = _sparsest_fit(X, y)
    if explained < MIN_EXPLAINED:
        relative = float(np.linalg.norm(y)) / max(size, 1e-300)
        return Diagnosis(eq, round(explained, 6), (), (
            f"the terms of {eq} explain only {100 * explained:.1f} % of the difference between "
            f"the law's commands and {eq} ({relative:.2g} of the commands' size): its mistake "
            f"is not one term missing, flipped or scaled (another plan or timing, another "
            f"design?), so no term is named"), n)
    by_id = {t.id: t for t in reference.terms}
    c_of = dict(zip(ids, (float(c) for c in coef), strict=True))
    present = [t for t in reference.terms if abs(c_of[t.id]) > MIN_COEFFICIENT]
    findings = []
    for t in present:
        instead = next((m for m in present if m.replaces == t.id and _near(c_of[m.id], 1.0)),
                       None)
        findings.append(Finding(t.id, t.symbol, round(c_of[t.id], 6),
                                read_coefficient(t, c_of[t.id], eq, replaced_by=instead,
                                                 factors=(factors or {}).get(t.id, ()))))
    if not findings:
        message = (f"the difference from {eq} is in no term of it with a coefficient above "
                   f"{MIN_COEFFICIENT:g}")
    else:
        message = (f"the law's commands differ from {eq} by "
                   + ", ".join(f"{f.coefficient:+.3g} x ({by_id[f.id].symbol})"
                               for f in findings)
                   + f" ({100 * explained:.1f} % of the difference explained, {n} states)")
    return Diagnosis(eq, round(explained, 6), tuple(findings), message, n)


def _sparsest_fit(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Least squares of y over the fewest columns of X that explain it as well as all do.

    Fits over every column first; then tries every set of columns, smallest first (an
    exercise declares a handful), and keeps the best of the first size whose unexplained
    part is within SPARSE_SLACK of the full fit's (or below SPARSE_FLOOR). A law with one
    mistake is then told that one, not a blend of look-alike columns, and a small missing
    term (c beside g) is not dropped for a sparser fit.

    Returns:
        The coefficients (zero outside the set) and the fraction of |y|^2 explained.
    """
    norms = np.linalg.norm(X, axis=0)
    live = [j for j in range(X.shape[1]) if norms[j] > 1e-12 * max(float(norms.max()), 1e-300)]
    yy = float(y @ y)

    def solve(cols: tuple[int, ...]) -> tuple[np.ndarray, float]:
        coef = np.zeros(X.shape[1])
        if cols:
            A = X[:, cols] / norms[list(cols)]
            sol, *_ = np.linalg.lstsq(A, y, rcond=1e-10)
            coef[list(cols)] = sol / norms[list(cols)]
        rest = y - X @ coef
        return coef, max(0.0, 1.0 - float(rest @ rest) / yy)

    full = solve(tuple(live))
    enough = min(1.0 - MIN_EXPLAINED, max(SPARSE_SLACK * (1.0 - full[1]), SPARSE_FLOOR))
    if len(live) <= MAX_SUBSET_COLUMNS:
        for size in range(1, len(live)):
            best = max((solve(cols) for cols in itertools.combinations(live, size)),
                       key=lambda fitted: fitted[1])
            if 1.0 - best[1] <= enough:
                return best
    return full


def diagnosis_rows(traj: Trajectory, steps_per_control: int, max_states: int = MAX_STATES
                   ) -> np.ndarray:
    """At most ``max_states`` evenly spaced rows of the control steps of ``traj``."""
    rows = np.arange(0, traj.n_steps, max(1, int(steps_per_control)))
    if len(rows) > max_states:
        rows = rows[np.unique(np.linspace(0, len(rows) - 1, max_states).round().astype(int))]
    return rows


def diagnose(experiment: Experiment, traj: Trajectory, scenario: Scenario) -> Diagnosis:
    """The diagnosis of a failing (or stopped) run of ``experiment``.

    Uses the states recorded before the run stopped, if it did.
    """
    exercise = scenario.exercise
    ref = exercise.diagnosis.get(scenario.controller.type)
    if ref is None or not hasattr(experiment, "terms"):
        return Diagnosis("", None, (), f"exercise {exercise.name} declares no terms of its "
                         f"law for {scenario.controller.type}: no diagnosis")
    if scenario.design == "own":
        return Diagnosis(ref.equation, None, (), (
            f"design: own: the law is of its own design, so its commands are not compared "
            f"with the exam's law {ref.equation}"))
    rows = diagnosis_rows(traj, scenario.steps_per_control)
    if not len(rows):
        return Diagnosis(ref.equation, None, (), "no step was recorded before the run "
                         "stopped: there is no command to compare")
    columns = experiment.terms(traj, rows)
    known = getattr(experiment, "known_factors", None)
    d = fit(ref, traj.command[rows], columns, factors=known() if known is not None else None)
    if traj.n_steps < scenario.n_steps:
        d = Diagnosis(d.reference, d.explained, d.terms,
                      d.message + f"; on the {traj.n_steps} step(s) recorded before the run "
                      "stopped", d.states)
    return d


# --- MuJoCo's rigid-body terms at recorded states ------------------------------------


def rigid_body_terms(model: mujoco.MjModel, q: np.ndarray, qdot: np.ndarray,
                     dofs: Sequence[int] | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's M(q), c(q, qdot) and g(q) at each state, on a scratch MjData.

    M from mj_fullM; g from mj_rne at zero velocity and zero acceleration; c from mj_rne
    at the state's velocity, less g.

    Args:
        model: the compiled model.
        q: (n, nq) positions.
        qdot: (n, nv) velocities.
        dofs: the dofs to keep (all by default).

    Returns:
        M (n, k, k), c (n, k), g (n, k) with k = len(dofs).
    """
    d = mujoco.MjData(model)
    idx = np.arange(model.nv) if dofs is None else np.asarray(dofs, int)
    n = len(q)
    M = np.empty((n, len(idx), len(idx)))
    c, g = np.empty((n, len(idx))), np.empty((n, len(idx)))
    full = np.zeros((model.nv, model.nv))
    bias = np.zeros(model.nv)
    for k in range(n):
        d.qpos[:] = q[k]
        d.qvel[:] = 0.0
        mujoco.mj_fwdPosition(model, d)
        mujoco.mj_fwdVelocity(model, d)  # mj_rne reads the com velocities
        mujoco.mj_fullM(model, d, full)
        M[k] = full[np.ix_(idx, idx)]
        mujoco.mj_rne(model, d, 0, bias)
        g[k] = bias[idx]
        d.qvel[:] = qdot[k]
        mujoco.mj_fwdVelocity(model, d)
        mujoco.mj_rne(model, d, 0, bias)
        c[k] = bias[idx] - g[k]
    return M, c, g
