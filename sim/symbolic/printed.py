"""The printed solution as expressions, and each erratum as a computed difference.

Every formula of the exam's printed solution that the testbed relies on is written here
as printed, in the exam's symbols (c1 = cos q1, s13 = sin(q1 + q3), ...), keyed by its
equation number ("3", "14 q_f", ...; unnumbered lines by what they are: "v_p", "U2",
"q0"). Each is compared with the quantity derived by sim.symbolic from the robot
description (or, for exercise 2, from the boundary conditions): the difference
derived - printed is simplified exactly, and where it is not zero, the values of chosen
symbols that make it vanish are solved for ("vanishes for T = 1").

Printed numbers are kept as printed (strings, their digits); the derived value at the
exam's data is compared to the printed digits (half a unit of the last digit). Where a
number is wrong, an ``alternative``, a derived value at other data or by another reading
of a formula, shows where the printed digits come from (e.g. P_obs rounded to 0.736).

The exam's own definitions are applied to the printed text: d_i = l_i / 2 for the rods
of exercise 1, and d_c2 (printed in M and F^T M F of exercise 3) is d2. One reading of
the transcription is needed: the second line of F^T M E Adot F has lost its leading
sign; it is read as "+", the sign of the matrix product.
"""

from __future__ import annotations

import math
import pickle
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from decimal import Decimal
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from sim.analytic.pr_segment import PRSegment
from sim.params import PRSegmentParams, RPRParams
from sim.symbolic import cache as disk_cache
from sim.symbolic import derive, functions
from sim.symbolic import rest_plan_derivation as plan
from sim.symbolic.derive import reduce_trig
from sim.symbolic.description import DESCRIPTIONS, description

# --- the exam's data, as given in the text of the exam ------------------------------------

Q_BAR = (math.pi / 4, 0.25, -math.pi / 4)  # [rad, m, rad] exercise 1 [iii]
PDOT_D = (1.0, -1.0)  # [m/s]
OBSTACLE_RADIUS = 0.05  # [m]
ALPHA = 1.0  # step size of (6) in the printed evaluation (9)
T_EX3 = 2.0  # [s]


def p_obs_exact() -> tuple[float, float]:
    """P_obs = (0.1 + l1 sqrt 2, -0.1) [m] with the exam's l1."""
    return (0.1 + RPRParams().l1 * math.sqrt(2.0), -0.1)


P_OBS_ROUNDED = (0.736, -0.1)  # as the printed solution uses it ("P_obs = (0.736, -0.1)")


@dataclass(frozen=True)
class Fact:
    """A printed formula or number beside the derived one.

    Attributes:
        key: the equation number ("3", "14 q_f") or the line's name ("v_p", "q0").
        exercise: 1, 2 or 3.
        title: what it is.
        errata: the errata this fact is the evidence of; () for a line the errata call right.
        printed: the printed form (sympy Matrix) or numbers (numpy array).
        derived: the derived form or value.
        difference: derived - printed, simplified (Matrix) or numeric (array).
        zero: the difference is zero (numbers: within half a unit of the printed digits).
        vanishes: where a nonzero difference vanishes, solved for; "" when zero.
        numeric: True for printed numbers.
        printed_text: the printed digits (numbers only).
        alternative: (what, value) reproducing wrong printed digits, if any.
        sampled: for a form compared at random points rather than simplified (the
            reduced dynamics against the KKT system, whose exact simplification takes
            minutes), the number of points; the difference is then the largest relative one.
    """

    key: str
    exercise: int
    title: str
    errata: tuple[str, ...]
    printed: Any
    derived: Any
    difference: Any
    zero: bool
    vanishes: str
    numeric: bool = False
    printed_text: Any = None
    alternative: tuple[str, Any] | None = None
    sampled: int = 0

    @property
    def max_abs_difference(self) -> float:
        """Max |derived - printed| (numbers only)."""
        return float(np.max(np.abs(self.difference)))

    def alternative_matches(self) -> bool:
        """The alternative's value agrees with the printed digits."""
        if self.alternative is None:
            return False
        return _within_digits(np.asarray(self.alternative[1], float) - self.printed,
                              self.printed_text)

    def entries(self) -> list[tuple[str, Any, Any, Any]]:
        """(label, printed, derived, difference) of the entries that differ (all if zero)."""
        if self.numeric:
            return [("", self.printed, self.derived, self.difference)]
        P, D, X = (sp.Matrix(x) if isinstance(x, sp.MatrixBase) else sp.Matrix([[x]])
                   for x in (self.printed, self.derived, self.difference))
        if P.shape == (1, 1):
            return [("", P[0], D[0], X[0])]
        out = []
        for i in range(P.rows):
            for j in range(P.cols):
                if X[i, j] != 0 or self.zero:
                    label = f"[{i + 1}]" if 1 in P.shape else f"[{i + 1},{j + 1}]"
                    out.append((label, P[i, j], D[i, j], X[i, j]))
        return out


# --- simplification and solving -----------------------------------------------------------


def _as_matrix(x: Any) -> sp.Matrix:
    return sp.Matrix(x) if isinstance(x, sp.MatrixBase) else sp.Matrix([[x]])


def _trig_args(e: sp.Expr) -> list[sp.Symbol]:
    """Symbols that appear inside sin or cos (the angles to reduce)."""
    out: set[sp.Symbol] = set()
    for f in e.atoms(sp.sin, sp.cos):
        out |= {s for s in f.free_symbols if isinstance(s, sp.Symbol)}
    return sorted(out, key=lambda s: s.name)


def simplify_difference(e: sp.Expr) -> sp.Expr:
    """An exact simplification: over a common denominator, sines reduced, factored."""
    e = sp.together(sp.expand_trig(e))
    num, den = sp.fraction(e)
    num = reduce_trig(num, _trig_args(num))
    if num == 0:
        return sp.Integer(0)
    return sp.factor(num) / sp.factor(den)


def _numerators(diff: sp.Matrix) -> list[sp.Expr]:
    return [sp.fraction(sp.together(e))[0] for e in diff if e != 0]


def _open_factors(e: sp.Expr) -> list[sp.Expr]:
    """The factors of ``e`` that can vanish (constants and positive symbols dropped)."""
    _, factors = sp.factor_list(e)
    return [f for f, _ in factors
            if f.free_symbols and not (f.is_positive or f.is_negative or f.is_nonzero)]


def vanishing(diff: sp.Matrix, solve_for: Sequence[sp.Symbol] = (), gens: Sequence[sp.Expr] = ()) -> str:
    """Where every entry of ``diff`` vanishes, solved for ``solve_for``.

    With ``gens``, each numerator is split by the monomials in ``gens`` (the state:
    velocities, sin and cos of joint angles) and each coefficient must vanish: "for all
    states" rather than "at some state". Without ``solve_for``, the statement names the
    factors that can vanish (a condition on the state, which sympy's solve would give
    only in part for trigonometric equations).
    """
    eqs: list[sp.Expr] = []
    for num in _numerators(diff):
        if gens:
            eqs += [c for c in sp.Poly(num, *gens).coeffs() if c != 0]
        else:
            eqs.append(num)
    if not solve_for:
        sets = [_open_factors(e) for e in eqs]
        common = [f for f in sets[0] if all(f in other for other in sets[1:])]
        if common:
            return "vanishes only where " + " or ".join(f"{f} = 0" for f in common)
        return "vanishes only where " + " and ".join(
            "(" + " or ".join(f"{f} = 0" for f in fs) + ")" for fs in sets)
    sols = [sol for sol in sp.solve(eqs, list(solve_for), dict=True)
            # a positive symbol (a length, a mass) has no negative root
            if not any(k.is_positive and v.could_extract_minus_sign() for k, v in sol.items())]
    names = ", ".join(str(s) for s in solve_for)
    if not sols:
        return f"vanishes for no value of {names}"
    alts = [", ".join(f"{k} = {v}" for k, v in sorted(sol.items(), key=lambda kv: str(kv[0])))
            for sol in sols]
    return "vanishes for " + " or ".join(alts)


def _symbolic(key: str, exercise: int, title: str, errata: tuple[str, ...], printed: Any,
              derived: Any, *, solve_for: Sequence[sp.Symbol] = (),
              gens: Sequence[sp.Expr] = (), ratio: bool = False) -> Fact:
    P, D = _as_matrix(printed), _as_matrix(derived)
    if P.shape != D.shape:
        raise ValueError(f"{key}: printed shape {P.shape} != derived shape {D.shape}")
    raw = (D - P).applyfunc(sp.together)
    X = raw.applyfunc(simplify_difference)
    raw = sp.Matrix(raw.rows, raw.cols, [r if x != 0 else 0 for r, x in zip(raw, X, strict=True)])
    zero = all(e == 0 for e in X)
    # Shown: the shorter of the reduced form and the factored difference as it comes.
    shown = sp.Matrix(X.rows, X.cols, [min((x, sp.factor(r)), key=sp.count_ops)
                                       for x, r in zip(X, raw, strict=True)])
    if zero:
        where = ""
    elif ratio:
        # The difference is a fixed multiple of the derived form: say which.
        ratios = {sp.simplify(x / d) for x, d in zip(X, D, strict=True) if x != 0}
        where = (f"derived - printed = ({ratios.pop()}) derived: vanishes only where the "
                 "derived form does" if len(ratios) == 1 else "no common ratio")
    else:
        # Solving needs the reduced form (sin^2 + cos^2 = 1 applied); a condition on the
        # state reads better from the factors of the difference as it comes.
        where = vanishing(X if solve_for else raw, solve_for, gens)
    shape_of = (lambda x: x) if isinstance(printed, sp.MatrixBase) else (lambda x: x[0])
    return Fact(key, exercise, title, errata, shape_of(P), shape_of(D), shape_of(shown), zero, where)


def _decimals(text: str) -> int:
    exp = Decimal(text).as_tuple().exponent
    return -exp if isinstance(exp, int) and exp < 0 else 0


def _within_digits(diff: np.ndarray, text: Any) -> bool:
    tol = np.vectorize(lambda s: 0.5 * 10.0 ** (-_decimals(s)))(np.asarray(text, dtype=object))
    return bool(np.all(np.abs(diff) <= tol.astype(float) + 1e-12))


def _numeric(key: str, exercise: int, title: str, errata: tuple[str, ...], printed_text: Any,
             derived: Any, alternative: tuple[str, Any] | None = None) -> Fact:
    printed = np.asarray(np.vectorize(float)(np.asarray(printed_text, dtype=object)), dtype=float)
    derived = np.asarray(derived, dtype=float).reshape(printed.shape)
    diff = derived - printed
    zero = _within_digits(diff, printed_text)
    fact = Fact(key, exercise, title, errata, printed, derived, diff, zero,
                "" if zero else "differs beyond the printed digits", numeric=True,
                printed_text=printed_text, alternative=alternative)
    if not zero and alternative is not None:
        verdict = "reproduces" if fact.alternative_matches() else "does not reproduce"
        fact = Fact(**{**fact.__dict__, "vanishes": f"{alternative[0]} {verdict} the printed digits"})
    return fact


# --- exercise 1 ------------------------------------------------------------------------------


def _exercise1() -> list[Fact]:

    d = derive("rpr")
    s = d.symbols.table
    q1, q2, q3 = d.symbols.q
    qd1, qd2, qd3 = d.symbols.qdot
    l1, l2, l3, m1, m2, m3, mp, Ip = (s[n] for n in ("l1", "l2", "l3", "m1", "m2", "m3", "mp", "Ip"))
    c1, s1, c3, s3 = sp.cos(q1), sp.sin(q1), sp.cos(q3), sp.sin(q3)
    c13, s13, s2 = sp.cos(q1 + q3), sp.sin(q1 + q3), sp.sin(q2)
    d2, d3 = l2 / 2, l3 / 2  # "d_i = l_i / 2"
    out: list[Fact] = []
    f_printed = sp.Matrix([l1 * c1 - q2 * s1 + l3 * c13, l1 * s1 + q2 * c1 + l3 * s13])
    out.append(_symbolic("f", 1, "direct kinematics p = f(q) of P", (), f_printed, d["p"]))
    J_printed = sp.Matrix([[-(l1 * s1 + q2 * c1 + l3 * s13), -s2, -l3 * s13],
                           [l1 * c1 - q2 * s1 + l3 * c13, c1, l3 * c13]])
    out.append(_symbolic("3", 1, "J(q) = df/dq", ("E1",), J_printed, d["J"]))

    qdot = sp.Matrix(d.symbols.qdot)

    def speed2(point: Any) -> sp.Expr:
        v = sp.Matrix(point).jacobian(d.symbols.q) * qdot
        return (v.T * v)[0]

    vc2 = (l1**2 + (q2 - d2) ** 2) * qd1**2 + qd2**2 + 2 * l1 * qd1 * qd2
    out.append(_symbolic("v_c2", 1, "|v_c2|^2 of link 2's centre of mass", (), vc2,
                         speed2(d["pc_link2"])))
    vc3 = ((l1**2 + q2**2 + d3**2 + 2 * l1 * d3 * c3 + 2 * q2 * d3 * s3) * qd1**2 + qd2**2
           + d3**2 * qd3**2 + 2 * (l1 + d3 * c3) * qd1 * qd2
           + 2 * d3 * (d3 + l1 * c3 + q2 * s3) * qd1 * qd3 + 2 * d3 * c3 * qd2 * qd3)
    out.append(_symbolic("v_c3", 1, "|v_c3|^2 of link 3's centre of mass", (), vc3,
                         speed2(d["pc_link3"])))
    vp = ((l1**2 + q2**2 + l3**2 + 2 * l1 * l3 * c3 + 2 * q2 * l3 * s3) * qd1**2 + qd2**2
          + l3**2 * qd3**2 + 2 * (l1 + l3 * c3) * qd1 * qd2
          + 2 * l3 * (l3 + l2 * c3 + q3 * s3) * qd1 * qd3 + 2 * l3 * c3 * qd2 * qd3)
    out.append(_symbolic("v_p", 1, "|v_p|^2 of the payload", ("E2",), vp, speed2(d["p"]),
                         solve_for=[l2, q3], gens=[qd1, qd2, qd3, c3, s3]))
    k = m3 * l3 / 2 + mp * l3
    m11 = (m1 * l1**2 / 3 + m2 * (l1**2 + l2**2 / 3 + q2**2 - l2 * q2)
           + m3 * (l1**2 + l3**2 / 3 + q2**2 + l1 * l3 * c3 + q2 * l3 * s3)
           + Ip + mp * (l1**2 + l3**2 + q2**2 + 2 * l1 * l3 * c3 + 2 * q2 * l3 * s3))
    m12 = (m2 + m3 + mp) * l1 + k * c3
    m13 = Ip + mp * l3**2 + m3 * l3**2 / 3 + k * (l1 * c3 + q2 * s3)
    m22 = m2 + m3 + mp
    m23 = k * c3
    m33 = m3 * l3**2 / 3 + Ip + mp * l3**2
    M_printed = sp.Matrix([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])
    out.append(_symbolic("4", 1, "M(q), the inertia matrix", (), M_printed, d["M"]))
    a_printed = sp.Matrix([l1 * c1 - (q2 - l2) * s1, l1 * s1 + (q2 - l2) * c1])
    out.append(_symbolic("a", 1, "a(q), link 2's lower end A", (), a_printed, d["p_A"]))
    da_printed = sp.Matrix([[-l1 * s1 - (q2 - l2) * c1, -s1, 0], [l1 * c1 - (q2 - l2) * s1, c1, 0]])
    out.append(_symbolic("da/dq", 1, "the Jacobian of a(q)", (), da_printed,
                         d["p_A"].jacobian(d.symbols.q)))
    out.append(_gradient_fact(d["p_A"], d.symbols.q))

    # Numbers at the exam's data.
    fns = functions("rpr")

    p = RPRParams()
    qb = np.array(Q_BAR)
    J, M = fns.J(qb, p), fns.M(qb, p)
    Minv = np.linalg.inv(M)
    JM = Minv @ J.T @ np.linalg.inv(J @ Minv @ J.T)  # (2): M^-1 J^T (J M^-1 J^T)^-1
    out.append(_numeric("J(qbar)", 1, "J at q = qbar", (),
                        [["-0.495", "-0.7071", "0"], ["0.4914", "0.7071", "0.35"]], J))
    out.append(_numeric("M(qbar)", 1, "M at q = qbar", (),
                        [["5.6126", "8.1899", "0.6163"], ["8.1899", "16", "0.9899"],
                         ["0.6163", "0.9899", "0.4183"]], M))
    out.append(_numeric("J_M#(qbar)", 1, "the weighted pseudoinverse at qbar", (),
                        [["-2.0329", "0.1042"], ["0.0088", "-0.0729"], ["2.8365", "2.8582"]], JM))
    pdot = np.array(PDOT_D)
    out.append(_numeric("5", 1, "qdot_r^[i] = J_M# pdot_d", (), ["-2.1371", "0.0818", "-0.0217"],
                        JM @ pdot))
    a_fn, da_fn = fns.p_A, _lambdified_jacobian("rpr", "p_A")

    def clearance(center: Sequence[float]) -> tuple[np.ndarray, float, np.ndarray]:
        a = a_fn(qb, p)
        rho = float(np.linalg.norm(a - center))
        b = np.asarray(center) + OBSTACLE_RADIUS * (a - center) / rho
        grad = da_fn(qb, p).T @ (a - center) / rho  # the derived gradient of (8)
        return b, rho - OBSTACLE_RADIUS, grad

    exact, rounded = p_obs_exact(), P_OBS_ROUNDED
    b_e, H_e, grad_e = clearance(exact)
    b_r, H_r, grad_r = clearance(rounded)
    out.append(_numeric("a(qbar)", 1, "a at qbar", (), ["0.6364", "0"], a_fn(qb, p)))
    out.append(_numeric("7", 1, "H_obs(qbar) = |a - b| with P_obs = (0.1 + l1 sqrt 2, -0.1)",
                        ("E4",), ["0.0911"], [H_e],
                        alternative=("H_obs with P_obs rounded to (0.736, -0.1)", [H_r])))
    out.append(_numeric("b", 1, "b, the closest point of the obstacle", ("E4",),
                        ["0.7007", "-0.0646"], b_e,
                        alternative=("b with P_obs rounded to (0.736, -0.1)", b_r)))
    out.append(_numeric("grad H(qbar)", 1, "grad H_obs at qbar (P_obs rounded, as printed)", (),
                        ["0.4509", "1", "0"], grad_r))
    qr_ii = JM @ pdot + ALPHA * (np.eye(3) - JM @ J) @ grad_r
    out.append(_numeric("9", 1, "qdot_r^[ii] for alpha = 1 (P_obs rounded, as printed)", (),
                        ["-3.6742", "1.1577", "-0.0373"], qr_ii))
    return out


def _lambdified_jacobian(model: str, point: str) -> Callable[..., np.ndarray]:

    d = derive(model)
    J = d[point].jacobian(d.symbols.q)
    f = sp.lambdify([list(d.symbols.q), list(d.symbols.params)], J, modules=["numpy"])
    desc = description(model)

    def call(q: np.ndarray, params: Any) -> np.ndarray:
        v = desc.values(params)
        return np.asarray(f(list(q), [v[x.name] for x in desc.params]), dtype=float)

    return call


def _gradient_fact(a: sp.Matrix, q: Sequence[sp.Symbol]) -> Fact:
    """(8): grad H_obs; H_obs = |a(q) - P_obs| - r, differentiated through a.

    The difference is computed with a - P_obs = rho (cos phi, sin phi), rho = r + delta
    (a outside the obstacle, where the clearance is positive).
    """
    rx, ry = sp.symbols("P_obsx P_obsy", real=True)
    r, delta, rho = sp.Symbol("r", positive=True), sp.Symbol("delta", positive=True), \
        sp.Symbol("rho", positive=True)
    phi = sp.Symbol("phi", real=True)
    ax, ay = sp.symbols("a_x a_y", real=True)
    Ja = sp.Matrix(a).jacobian(q)
    H = sp.sqrt((ax - rx) ** 2 + (ay - ry) ** 2) - r
    derived = Ja.T * sp.Matrix([sp.diff(H, ax), sp.diff(H, ay)])  # chain rule through a(q)
    av = sp.Matrix([ax, ay])
    pobs = sp.Matrix([rx, ry])
    norm = lambda v: sp.sqrt((v.T * v)[0])  # noqa: E731
    b = pobs + r * (av - pobs) / norm(av - pobs)
    printed = sp.Rational(1, 2) * (1 / norm(av - b)) * Ja.T * (av - b)
    polar = {ax: rx + rho * sp.cos(phi), ay: ry + rho * sp.sin(phi)}
    at = lambda m: m.subs(polar).subs(rho, r + delta).applyfunc(sp.simplify)  # noqa: E731
    return _symbolic("8", 1, "grad H_obs(q) = (dH_obs/dq)^T", ("E3",), at(printed), at(derived),
                     ratio=True)


# --- exercise 2 ------------------------------------------------------------------------------


def _exercise2() -> list[Fact]:
    d = plan.derive()
    q0, qd0, T, t, A = plan.q0, plan.qdot0, plan.T, plan.t, plan.A_max
    out = [
        _symbolic("12", 2, "coefficients (a, b, c, d) of the cubic (12) under (11)", ("E5",),
                  sp.Matrix([qd0 / 3, -qd0, qd0, q0]), d["coefficients"], solve_for=[T], gens=[qd0]),
        _symbolic("13", 2, "q_d(t)", ("E6",),
                  qd0 / 3 * (t / T) ** 3 - qd0 * (t / T) ** 2 + qd0 * (t / T) + q0, d["q_d"],
                  solve_for=[T], gens=[qd0, t]),
        _symbolic("14 q_f", 2, "q_f = q_d(T)", ("E7",), q0 + qd0 / 3, d["q_f"],
                  solve_for=[T], gens=[qd0]),
        _symbolic("14 qddot_0", 2, "qddot_0 = qddot_d(0)", ("E7",), -2 * qd0 / T**2, d["qddot_0"],
                  solve_for=[T], gens=[qd0]),
        _symbolic("15", 2, "u(t) = qddot_d(t) on [0, T]", ("E8",), 2 * qd0 / T**2 * (t / T - 1),
                  d["u"], solve_for=[T], gens=[qd0, t]),
        _symbolic("16", 2, "k, the minimum uniform time scale", ("E9",),
                  1 / T * sp.sqrt(2 * sp.Abs(qd0) / A), d["k"], solve_for=[A]),
    ]
    return out


# --- exercise 3 ------------------------------------------------------------------------------


def _exercise3() -> list[Fact]:

    d = derive("pr_segment")
    s = d.symbols.table
    q1, q2 = d.symbols.q
    qd1, qd2 = d.symbols.qdot
    L, d2, m1, m2, I2, g0 = (s[n] for n in ("L", "d2", "m1", "m2", "I2", "g0"))
    xA, yA, xB, yB = (s[n] for n in ("xA", "yA", "xB", "yB"))
    c2, s2 = sp.cos(q2), sp.sin(q2)
    dc2 = d2  # the printed d_c2 is d2
    dx, dy = xA - xB, yA - yB
    bF = L * c2 / dy + L * s2 / dx  # the bracket of F (22)
    bA = L * c2 / dx - L * s2 / dy  # the bracket of Adot
    M, c, g = d["M"], d["c"], d["g"]
    out: list[Fact] = []
    M_printed = sp.Matrix([[m1 + m2, m2 * d2 * c2], [m2 * d2 * c2, I2 + m2 * dc2**2]])
    out.append(_symbolic("17 M", 3, "M(q)", (), M_printed, M))
    U2_printed = m2 * g0 * (q1 + s2)
    U2_derived = m2 * g0 * d["pc_link2"][1]
    out.append(_symbolic("U2", 3, "U2, the potential energy of link 2", ("E10",), U2_printed,
                         U2_derived, solve_for=[d2], gens=[s2]))
    g_printed = sp.Matrix([g0 * (m1 + m2), g0 * m2 * d2 * c2])
    out.append(_symbolic("17 g", 3, "g(q) = (dU/dq)^T", (), g_printed, g))
    dM = [M.diff(x) for x in d.symbols.q]
    C = [sp.Matrix(2, 2, lambda j, k, i=i: (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) / 2)
         for i in range(2)]
    out.append(_symbolic("17 C1", 3, "C1(q), Christoffel matrix of c1", (),
                         sp.Matrix([[0, 0], [0, -m2 * d2 * s2]]), C[0]))
    out.append(_symbolic("17 C2", 3, "C2(q), Christoffel matrix of c2", (), sp.zeros(2, 2), C[1]))
    out.append(_symbolic("17 c", 3, "c(q, qdot)", (), sp.Matrix([-m2 * d2 * s2 * qd2**2, 0]), c))
    f_printed = sp.Matrix([L * c2, q1 + L * s2])
    out.append(_symbolic("19 f", 3, "p = f(q)", (), f_printed, d["p"]))
    h_printed = (q1 + L * s2 - yB) / dy - (L * c2 - xB) / dx
    out.append(_symbolic("19", 3, "h(q) = k(f(q))", (), h_printed, d["h"]))
    out.append(_symbolic("20", 3, "A(q) = dh/dq", (), sp.Matrix([[1 / dy, bF]]), d["A"]))
    out.append(_symbolic("21", 3, "D", (), sp.Matrix([[0, dy]]), d["D"]))
    AD = sp.Matrix.vstack(d["A"], d["D"])
    out.append(_symbolic("21 det", 3, "det [A; D]", (), sp.Integer(1), AD.det()))
    EF_printed = sp.Matrix([[dy, -bF], [0, 1 / dy]])
    out.append(_symbolic("21 inv", 3, "[A; D]^-1 = [E F]", (), EF_printed,
                         sp.Matrix.hstack(d["E"], d["F"])))
    out.append(_symbolic("22", 3, "F(q)", (), sp.Matrix([-bF, 1 / dy]), d["F"]))
    out.append(_symbolic("Adot", 3, "Adot(q)", (), sp.Matrix([[0, bA * qd2]]), d["Adot"]))
    FtMF = (m1 + m2) * bF**2 + (I2 + m2 * dc2**2) / dy**2 - 2 * m2 * d2 * c2 / dy * bF
    out.append(_symbolic("23 FtMF", 3, "F^T M F", (), FtMF, d["FtMF"]))
    FtMEAdotF = -(m1 + m2) * bA**2 * qd2 + m2 * d2 * c2 / dy * bA * qd2
    out.append(_symbolic("23 FtMEAdotF", 3, "F^T M E Adot F", ("T2",), FtMEAdotF, d["FtMEAdotF"],
                         gens=[qd2]))
    out.append(_symbolic("24 EtMF", 3, "E^T M F", (), dy * (m2 * d2 * c2 / dy - (m1 + m2) * bF),
                         d["EtMF"]))
    out.append(_symbolic("24 EtMEAdotF", 3, "E^T M E Adot F", (), (m1 + m2) * dy * bA * qd2,
                         d["EtMEAdotF"]))
    MF_printed = sp.Matrix([-(m1 + m2) * bA + m2 * d2 * c2 / dy,
                            -m2 * d2 * c2 * bA + (I2 + m2 * d2**2) / dy])
    out.append(_symbolic("25 MF", 3, "M F", ("E12",), MF_printed, d["MF"]))
    MEAdot_printed = sp.Matrix([[0, (m1 + m2) * dy * bA * qd2], [0, m2 * d2 * c2 * dy * bA * qd2]])
    out.append(_symbolic("25 MEAdot", 3, "M E Adot", (), MEAdot_printed, d["MEAdot"]))
    q0_printed = sp.Matrix([yA - sp.sin(sp.acos(xA / L)), sp.acos(xA / L)])
    out.append(_symbolic("q0", 3, "q0 = f^-1(p_A)", ("T1",), q0_printed, d["q0"], solve_for=[L]))
    tau0_printed = M_printed * sp.Matrix([-bF, 1 / dy]) * d.symbols.vdot + g_printed
    at_rest = {x: 0 for x in d.symbols.qdot}
    out.append(_symbolic("26 form", 3, "(26), tau_0 = M F vdot_d + g: the law (25) at rest", (),
                         tau0_printed, d["tau"].subs(at_rest)))
    out += _kkt_facts(d, M_printed, c, g, sp.Matrix([[1 / dy, bF]]), sp.Matrix([[0, bA * qd2]]),
                      sp.Matrix([dy, 0]), sp.Matrix([-bF, 1 / dy]), sp.Matrix([[0, dy]]))
    # The printed timing: vdot_d = sddot_d; the derived vdot_d = D qddot_d (at t = 0).
    T, t = d.symbols.T, d.symbols.t
    delta = sp.sqrt(dx**2 + dy**2)
    vdot_printed = 6 * delta / T**2 * (1 - 2 * t / T)
    vdot_derived = d["vdot_d_path_cubic"].args[0][0]  # the branch on [0, T]
    out.append(_symbolic("vdot_d(0)", 3, "vdot_d(0), pseudo-acceleration at t = 0", ("E13",),
                         vdot_printed.subs(t, 0), vdot_derived.subs(t, 0), solve_for=[L]))
    # Numbers at the exam's data.
    fns = functions("pr_segment")
    p = PRSegmentParams()
    q0v = fns.q0(p)
    out.append(_numeric("Delta", 3, "Delta = |p_B - p_A|", (), ["1.0198"],
                        [math.hypot(p.A[0] - p.B[0], p.A[1] - p.B[1])]))
    out.append(_numeric("q0 value", 3, "q0 at the exam's data", (), ["1.2859", "0.7954"], q0v))
    out.append(_numeric("M(q0)", 3, "M(q0)", (), [["23", "3.36"], ["3.36", "4.08"]], fns.M(q0v, p)))
    out.append(_numeric("g(q0)", 3, "g(q0)", (), ["225.63", "32.96"], fns.g(q0v, p)))
    F0 = fns.F(q0v, p)
    out.append(_numeric("F(q0)", 3, "F(q0)", ("E11",), ["4.27", "1"], F0,
                        alternative=("F(q0) with its first entry's sign dropped", F0 * [-1, 1])))
    vd0 = fns.vdot_d_path_cubic(0.0, T_EX3, p)
    sdd0 = float(sp.lambdify([], vdot_printed.subs(t, 0).subs(T, T_EX3).subs(
        {x: v for x, v in zip(d.symbols.params, fns.values(p).values(), strict=True)}))())
    out.append(_numeric("vdot_d(0) value", 3, "vdot_d(0) at the exam's data", ("E13",), ["1.5297"],
                        [vd0], alternative=("sddot_d(0) = 6 Delta / T^2, the path acceleration", [sdd0])))
    tau0 = fns.tau_0_path_cubic(T_EX3, p)
    # The solution prints no tau(0): its law is (26) with F(q0) of the printed sign and
    # vdot_d(0) = sddot_d(0), which is what it evaluates to.
    printed_tau = fns.M(q0v, p) @ (F0 * [-1, 1]) * sdd0 + fns.g(q0v, p)
    out.append(_numeric("26", 3, "tau_0; the solution stops before its value, here (26) with the "
                        "printed F(q0) and vdot_d(0)", ("E14",), [f"{x:.2f}" for x in printed_tau], tau0))
    return out


def _kkt_facts(d: Any, M: sp.Matrix, c: sp.Matrix, g: sp.Matrix, A: sp.Matrix, Adot: sp.Matrix,
               E: sp.Matrix, F: sp.Matrix, D: sp.Matrix, n_points: int = 200) -> list[Fact]:
    """(23)-(25) in matrix form, built from the printed pieces, against the KKT system.

    The KKT system of M qddot + c + g = tau + A^T lambda, A qddot + Adot qdot = 0, solved
    for (qddot, lambda), is the constrained dynamics without (21)-(22): vdot = D qddot.
    The comparison is at ``n_points`` random states on the constraint (qdot = F v), torques
    and parameters; its exact simplification takes minutes.
    """
    s = d.symbols
    tau, qdot, vd = sp.Matrix(s.tau), sp.Matrix(s.qdot), s.vdot
    v = (D * qdot)[0]
    K = sp.Matrix(sp.BlockMatrix([[M, -A.T], [A, sp.zeros(1, 1)]]))
    x = K.LUsolve(sp.Matrix.vstack(tau - c - g, -(Adot * qdot)))
    vdot_kkt, lam_kkt = (D * x[:2, 0])[0], x[2]
    FtMF, FtMEAdotF = (F.T * M * F)[0], (F.T * M * E * Adot * F)[0]
    vdot_23 = ((F.T * (tau - c - g))[0] + FtMEAdotF * v) / FtMF
    lam_24 = ((E.T * M * F)[0] * vd - (E.T * M * E * Adot * F)[0] * v + (E.T * (c + g - tau))[0])
    tau_25 = M * F * vd + c + g - M * E * (Adot * qdot)[0]
    # (25) in the KKT system must give vdot = vdot_d and lambda = 0.
    x25 = K.LUsolve(sp.Matrix.vstack(tau_25 - c - g, -(Adot * qdot)))
    args = [list(s.q), list(s.qdot), list(s.tau), vd, list(s.params)]
    f = {k: sp.lambdify(args, e, modules=["numpy"], cse=True) for k, e in {
        "23": vdot_23 - vdot_kkt, "23 ref": vdot_kkt, "24": lam_24.subs(vd, vdot_kkt) - lam_kkt,
        "24 ref": sp.Matrix([lam_kkt, (E.T * (c + g - tau))[0]]),
        "25 vdot": (D * x25[:2, 0])[0] - vd, "25 lambda": x25[2], "25 ref": tau_25}.items()}
    rng = np.random.default_rng(24)
    worst = {"23": 0.0, "24": 0.0, "25": 0.0}
    for _ in range(n_points):
        L = float(rng.uniform(0.6, 1.6))
        xa, xb = (float(x) for x in rng.uniform(-0.8, 0.8, 2) * L)
        p = PRSegmentParams(L=L, d2=float(rng.uniform(0.1, 1) * L), m1=float(rng.uniform(1, 20)),
                            m2=float(rng.uniform(1, 10)), I2=float(rng.uniform(0.1, 2)),
                            g0=float(rng.uniform(1, 12)), A=(xa, float(rng.uniform(-1, 2))),
                            B=(xb, float(rng.uniform(-1, 2))))
        an = PRSegment.from_params(p)
        q = an.q_on_line(float(rng.uniform(0.2, 2.5)))
        a = [list(q), list(an.F(q) * rng.normal(0, 1)), list(rng.normal(0, 30, 2)),
             float(rng.normal(0, 2)), [d_ for d_ in _values("pr_segment", p)]]
        scale = {k: max(1.0, float(np.max(np.abs(f[f"{k} ref"](*a))))) for k in worst}
        worst["23"] = max(worst["23"], abs(float(f["23"](*a))) / scale["23"])
        worst["24"] = max(worst["24"], abs(float(f["24"](*a))) / scale["24"])
        worst["25"] = max(worst["25"], abs(float(f["25 vdot"](*a))) / scale["25"],
                          abs(float(f["25 lambda"](*a))) / scale["25"])
    titles = {"23": "(23) solved for vdot, against the KKT system",
              "24": "(24), lambda, against the KKT system",
              "25": "(25) in the KKT system: vdot = vdot_d and lambda = 0"}
    printed_forms = {"23": vdot_23, "24": lam_24, "25": tau_25}
    derived_forms = {"23": vdot_kkt, "24": lam_kkt, "25": x25}
    return [Fact(k, 3, titles[k], (), printed_forms[k], derived_forms[k], sp.Float(worst[k]),
                 worst[k] <= 1e-12, "", sampled=n_points) for k in worst]


def _values(model: str, params: Any) -> list[float]:

    desc = description(model)
    v = desc.values(params)
    return [v[p.name] for p in desc.params]


@cache
def facts() -> tuple[Fact, ...]:
    """Every printed formula or number of the exam that the testbed uses, compared.

    Computed once per process, and read back from the on-disk cache (sim.symbolic.cache)
    while nothing they depend on changed (``facts_key``): the exact simplifications take
    seconds, and every ``testbed check`` or ``report`` lists them.
    """
    path = facts_path()
    data = disk_cache.read_bytes(path)
    if data is not None:
        try:
            # Unevaluated: the expressions come back as they were stored (evaluated, a
            # Rational times a sum would be distributed, and the report would differ).
            with sp.evaluate(False):
                loaded = pickle.loads(data)
        except Exception:  # a truncated or foreign entry: computed anew below
            loaded = None
        if isinstance(loaded, tuple) and all(isinstance(f, Fact) for f in loaded):
            return loaded
    out = compute_facts()
    disk_cache.write_bytes(path, pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL))
    return out


def compute_facts() -> tuple[Fact, ...]:
    """The facts of ``facts``, computed (no cache)."""
    return (*_exercise1(), *_exercise2(), *_exercise3())


def facts_key() -> str:
    """What the facts depend on: the source that computes them, the descriptions, versions.

    The modules of sim.symbolic (the printed forms here, the derivation, exercise 2's
    closed forms), sim.params (the exam's data) and sim.analytic (the line's states of
    exercise 3), the digest of every robot description, and the versions of sympy,
    numpy and Python (the pickle's readers).
    """
    import platform


    root = Path(__file__).resolve().parent.parent
    files = [*sorted((root / "symbolic").glob("*.py")), root / "params.py",
             *sorted((root / "analytic").glob("*.py"))]
    digests = [f"{name}:{d.digest()}" for name, d in sorted(DESCRIPTIONS.items())]
    return disk_cache.source_key(files, [*digests, sp.__version__, np.__version__,
                                    platform.python_version()])


def facts_path() -> Path:
    """Where the facts are cached."""
    return disk_cache.cache_dir().parent / "errata" / f"facts-{facts_key()}.pickle"


def by_key() -> dict[str, Fact]:
    """The facts by key."""
    return {f.key: f for f in facts()}


def errata_facts() -> dict[str, list[Fact]]:
    """For each erratum id, the facts that are its evidence."""
    out: dict[str, list[Fact]] = {}
    for f in facts():
        for eid in f.errata:
            out.setdefault(eid, []).append(f)
    return out
