"""A student's answers, checked against the derived quantities (or against a run).

``check_answers("ex2", {"q_f": "q0 + T*qdot0/3", "qddot_0": "-2*qdot0/T"}, data)`` returns
one sim.checks.Check per answer, named ``answers.<name>``:

- an expression (a string, or nested lists of strings for a vector or matrix) is parsed
  with sympy in the problem's symbols and compared *symbolically* with the derived
  quantity (the difference is simplified exactly), and numerically at ``data``; it
  passes only if the difference is zero as a formula (an answer right only at the
  scenario's data, as the printed q_f = q0 + qdot0/3 is at T = 1, fails);
- a number (or nested lists of numbers) is compared with the derived value at ``data``
  to the digits given: within half a unit of its last digit (185.78: 0.005).

With ``simulated`` (name -> value measured in a run, e.g. q(T) for ``q_f``), an answer
named there is compared with that value instead, numerically, within ``simulated_tol``
(or the digits given, if coarser): for a law of another design, whose run the exam's
derivation does not describe.

Problems, their symbols and quantities (``QUANTITIES``):

| problem | symbols | quantities | data keys |
|---|---|---|---|
| ex1 (RPR) | q1 q2 q3 l1 l2 l3 m1 m2 m3 mp Ip | p J M qdot_r | params, q, pdot_d |
| ex2 (per joint) | q0 qdot0 T t A_max | q_f qddot_0 q_d u k | q0, qdot0, T, A_max (for k), t (for q_d, u) |
| ex3 (PR on AB) | q1 q2 qdot1 qdot2 L d2 m1 m2 I2 g0 xA yA xB yB T | p J M c g h A F q0 |  |
|  |  | vdot_d_0 tau_0 | params, T, timing, q, qdot |

In ex2, k is evaluated at the worst joint i* = argmax |qdot0_i| / A_max_i. In ex3, q
defaults to q0 of the inverse kinematics at A and qdot to rest; tau_0 and vdot_d_0
follow ``timing`` ("path_cubic" or "q2_cubic", default path_cubic).

Raises ScenarioError (exit 2) naming ``answers.<name>`` for an unknown quantity, an
expression that does not parse or uses a symbol the problem does not have, or a value
of the wrong shape.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from typing import Any

import numpy as np
import sympy as sp
from sympy.parsing.sympy_parser import parse_expr, standard_transformations

from sim.checks import Check
from sim.errors import ScenarioError

NUMERIC_TOL = 1e-9  # [same unit as the quantity] expression answers vs derived, at the data


@dataclass(frozen=True)
class Known:
    """A quantity an answer may name: its derived form and its value at the data."""

    expr: Any  # sympy expression or Matrix
    value: Callable[[Mapping[str, Any]], np.ndarray]


@dataclass(frozen=True)
class Problem:
    """The symbols and quantities of one exercise, and how data gives symbol values."""

    symbols: dict[str, sp.Symbol]
    quantities: dict[str, Known]
    values: Callable[[Mapping[str, Any], str], dict[sp.Symbol, Any]]  # (data, quantity)


def _motion_time(data: Mapping[str, Any]) -> float:
    """The controller's motion time T [s] from the data (no default: it is the scenario's)."""
    if data.get("T") is None:
        raise ScenarioError("expected the motion time T in the data of the answers", key="answers")
    return float(data["T"])


def _robot_problem(model: str, names: tuple[str, ...]) -> Problem:
    from sim.symbolic import derive, functions

    d = derive(model)
    fns = functions(model)
    s = d.symbols
    table = {x.name: x for x in (*s.q, *s.qdot, *s.params)}
    if model == "pr_segment":
        table["T"] = s.T

    def state(data: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, Any]:
        params = data.get("params")
        if "q" in data and data["q"] is not None:
            q = np.asarray(data["q"], float)
        else:
            q = fns.q0(params) if model == "pr_segment" else np.zeros(len(s.q))
        qdot = np.asarray(data.get("qdot") if data.get("qdot") is not None else np.zeros(len(s.q)), float)
        return q, qdot, params

    def values(data: Mapping[str, Any], name: str) -> dict[sp.Symbol, Any]:
        q, qdot, params = state(data)
        out: dict[sp.Symbol, Any] = dict(zip(s.q, q, strict=True))
        out.update(zip(s.qdot, qdot, strict=True))
        out.update({table[k]: v for k, v in fns.values(params).items()})
        if "T" in table and data.get("T") is not None:
            out[table["T"]] = _motion_time(data)
        return out

    def generic(name: str) -> Known:
        f = fns[name]

        def value(data: Mapping[str, Any]) -> np.ndarray:
            q, qdot, params = state(data)
            args = {"q": q, "qdot": qdot, "T": _motion_time(data) if "T" in f.inputs else 0.0}
            return np.asarray(f(*(args[k] for k in f.inputs), params), float)

        return Known(d[name], value)

    quantities = {n: generic(n) for n in names}
    if model == "rpr":
        def qdot_r(data: Mapping[str, Any]) -> np.ndarray:
            q, _, params = state(data)
            Jv, Mv = fns.J(q, params), fns.M(q, params)
            Minv = np.linalg.inv(Mv)
            return Minv @ Jv.T @ np.linalg.solve(Jv @ Minv @ Jv.T, np.asarray(data["pdot_d"], float))

        quantities["qdot_r"] = Known(None, qdot_r)  # numbers only
    if model == "pr_segment":
        def timed(base: str, at_zero: bool) -> Known:
            def value(data: Mapping[str, Any]) -> np.ndarray:
                name = f"{base}_{data.get('timing', 'path_cubic')}"
                f = fns[name]
                T = _motion_time(data)
                return np.asarray(f(0.0, T, data.get("params")) if at_zero else f(T, data.get("params")))

            return Known(None, value)

        quantities["tau_0"] = timed("tau_0", at_zero=False)
        quantities["vdot_d_0"] = timed("vdot_d", at_zero=True)
    return Problem(table, quantities, values)


def _ex2() -> Problem:
    from sim.symbolic import rest_plan_derivation as ex2

    d = ex2.derive()

    def values(data: Mapping[str, Any], name: str) -> dict[sp.Symbol, Any]:
        """Per joint (vectors); for k, the worst joint's qdot0 and A_max (scalars)."""
        out: dict[sp.Symbol, Any] = {ex2.q0: np.asarray(data["q0"], float),
                                     ex2.qdot0: np.asarray(data["qdot0"], float),
                                     ex2.T: float(data["T"]), ex2.t: float(data.get("t", 0.0)),
                                     ex2.A_max: np.nan}
        if name == "k":
            if data.get("A_max") is None:
                raise ScenarioError("k needs the controller's A_max", key="answers.k")
            A = np.asarray(data["A_max"], float)
            i = int(np.argmax(np.abs(out[ex2.qdot0]) / A))  # i*
            out[ex2.A_max], out[ex2.qdot0], out[ex2.q0] = float(A[i]), float(out[ex2.qdot0][i]), 0.0
        return out

    def at(name: str) -> Known:
        expr = d[name]

        def value(data: Mapping[str, Any]) -> np.ndarray:
            v = values(data, name)
            f = sp.lambdify(list(v), expr, modules=["numpy"])
            shape = np.shape(v[ex2.q0])
            return np.asarray(f(*v.values()), float) * np.ones(shape)

        return Known(expr, value)

    return Problem(dict(ex2.SYMBOLS), {n: at(n) for n in ("q_f", "qddot_0", "q_d", "u", "k")}, values)


_PROBLEMS: dict[str, Callable[[], Problem]] = {
    "ex1": lambda: _robot_problem("rpr", ("p", "J", "M")),
    "ex2": _ex2,
    "ex3": lambda: _robot_problem("pr_segment", ("p", "J", "M", "c", "g", "h", "A", "F", "q0")),
}
QUANTITIES: dict[str, tuple[str, ...]] = {
    "ex1": ("p", "J", "M", "qdot_r"),
    "ex2": ("q_f", "qddot_0", "q_d", "u", "k"),
    "ex3": ("p", "J", "M", "c", "g", "h", "A", "F", "q0", "vdot_d_0", "tau_0"),
}
"""The quantities an answer may name, per problem."""


def _digits_tol(x: Any) -> float:
    try:
        exp = Decimal(str(x)).as_tuple().exponent
    except InvalidOperation:
        return 0.0
    return 0.5 * 10.0 ** exp if isinstance(exp, int) else 0.0


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _leaves(x: Any) -> list[Any]:
    return [y for item in x for y in _leaves(item)] if isinstance(x, (list, tuple)) else [x]


_ALLOWED = re.compile(r"[A-Za-z0-9_+\-*/^(). ,]*")
_FUNCTIONS = {"sin", "cos", "tan", "sqrt", "Abs", "abs", "acos", "asin", "atan", "atan2", "exp",
              "log", "pi"}


def _parse(text: str, problem: Problem, key: str) -> sp.Expr:
    # parse_expr evaluates Python: only arithmetic, the problem's symbols and a few
    # functions may reach it.
    names = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text))
    if not _ALLOWED.fullmatch(text) or "__" in text or names - set(problem.symbols) - _FUNCTIONS:
        bad = sorted(names - set(problem.symbols) - _FUNCTIONS)
        what = f"unknown symbol(s) {', '.join(bad)}" if bad else "unexpected characters"
        raise ScenarioError(f"{what} in {text!r}; expected arithmetic in the symbols "
                            f"{', '.join(problem.symbols)}", key=key)
    try:
        expr = parse_expr(text, local_dict=dict(problem.symbols), transformations=standard_transformations,
                          evaluate=True)
    except (SyntaxError, TypeError, ValueError, sp.SympifyError) as exc:
        raise ScenarioError(f"cannot parse {text!r} as an expression: {exc}", key=key) from None
    if not isinstance(expr, sp.Basic):
        raise ScenarioError(f"expected an expression, got {text!r}", key=key)
    unknown = sorted(str(s) for s in expr.free_symbols if s not in set(problem.symbols.values()))
    if unknown:
        raise ScenarioError(f"unknown symbol(s) {', '.join(unknown)} in {text!r}; expected "
                            f"symbols among {', '.join(problem.symbols)}", key=key)
    return expr


def _as_expr(answer: Any, problem: Problem, key: str) -> Any:
    if isinstance(answer, str):
        return _parse(answer, problem, key)
    rows = [_as_expr(a, problem, key) for a in answer]
    return sp.Matrix(rows) if not isinstance(rows[0], sp.MatrixBase) else sp.Matrix(
        [list(r) for r in rows])


def _matrix(x: Any) -> sp.Matrix:
    return sp.Matrix(x) if isinstance(x, sp.MatrixBase) else sp.Matrix([[x]])


def _numeric(expr: Any, values: dict[sp.Symbol, Any]) -> np.ndarray:
    syms = list(values)
    f = sp.lambdify(syms, expr, modules=["numpy"])
    return np.asarray(f(*values.values()), dtype=float)


def check_answers(problem: str, answers: Mapping[str, Any], data: Mapping[str, Any], *,
                  simulated: Mapping[str, Any] | None = None, simulated_tol: float = 1e-6) -> list[Check]:
    """One Check per answer: symbolic and numeric against the derivation, or against a run.

    Args:
        problem: "ex1", "ex2" or "ex3" (see the module's table).
        answers: quantity name -> expression (str, nested lists of str) or number(s).
        data: the scenario's values (module table).
        simulated: quantity name -> value from a run; those answers are compared with it.
        simulated_tol: absolute tolerance against ``simulated`` values.

    Raises:
        ScenarioError: unknown problem or quantity, unparsable expression, unknown symbol,
            a value of the wrong shape or type (key ``answers.<name>``).
    """
    if problem not in _PROBLEMS:
        raise ScenarioError(f"unknown problem {problem!r}; expected one of {', '.join(_PROBLEMS)}",
                            key="answers")
    p = _PROBLEMS[problem]()
    simulated = dict(simulated or {})
    checks = []
    for name, answer in answers.items():
        key = f"answers.{name}"
        if name not in QUANTITIES[problem]:
            raise ScenarioError(f"unknown quantity {name!r}; expected one of "
                                f"{', '.join(QUANTITIES[problem])}", key=key)
        known = p.quantities[name]
        leaves = _leaves(answer) if isinstance(answer, (list, tuple)) else [answer]
        if not leaves or not (all(isinstance(x, str) for x in leaves) or all(map(_is_number, leaves))):
            raise ScenarioError("expected an expression (string), a number, or a list of either, "
                                f"got {answer!r}", key=key)
        against_run = name in simulated
        reference = np.asarray(simulated[name] if against_run else known.value(data), float)
        if isinstance(leaves[0], str):
            expr = _as_expr(answer, p, key)
            values = p.values(data, name)
            missing = sorted(str(x) for x in _matrix(expr).free_symbols if x not in values)
            if missing:
                raise ScenarioError(f"the data give no value for {', '.join(missing)}", key=key)
            got = _numeric(expr, values)
            if got.shape != reference.shape and got.size == reference.size:
                got = got.reshape(reference.shape)
            if got.shape != reference.shape and got.ndim == 0:
                got = got * np.ones(reference.shape)
            symbolic_ok, note = True, ""
            if not against_run and known.expr is not None:
                from sim.symbolic.printed import simplify_difference

                derived = _matrix(known.expr)
                given = _matrix(expr)
                if given.shape != derived.shape and given.rows * given.cols == derived.rows * derived.cols:
                    given = given.reshape(*derived.shape)
                if given.shape != derived.shape:
                    raise ScenarioError(f"expected shape {derived.shape} for {name}, got {given.shape}",
                                        key=key)
                diff = derived - given
                diff = diff.applyfunc(simplify_difference)
                symbolic_ok = all(e == 0 for e in diff)
                shown = diff[0] if diff.shape == (1, 1) else diff.tolist()
                note = ("equal to the derived form" if symbolic_ok else
                        f"derived - answer = {shown}, not zero as a formula")
            tol: Any = simulated_tol if against_run else NUMERIC_TOL
        else:
            got = np.asarray(answer, float)
            symbolic_ok = True
            # Each entry to its own digits (0.5 units of its last digit).
            tol = np.asarray([_digits_tol(x) for x in leaves]).reshape(got.shape)
            if against_run:
                tol = np.maximum(tol, simulated_tol)
            note = "to the digits given"
        if got.shape != reference.shape:
            raise ScenarioError(f"expected shape {reference.shape} for {name}, got {got.shape}", key=key)
        diff = np.abs(got - reference)
        tols = np.broadcast_to(np.asarray(tol, float), diff.shape)
        worst = int(np.argmax(diff - tols)) if diff.size else 0
        within = bool(np.all(diff <= tols))
        err = float(diff.max()) if diff.size else 0.0
        shown_tol = float(tols.flat[worst]) if diff.size else float(np.max(tols))
        if not (np.isfinite(got).all() and np.isfinite(reference).all()):
            err, within = math.inf, False
        side = "the run" if against_run else "the derivation"
        checks.append(Check(name=key, analytic=reference.tolist() if reference.ndim else float(reference),
                            simulated=got.tolist() if got.ndim else float(got), error=err, tol=shown_tol,
                            passed=bool(symbolic_ok and within),
                            note=f"vs {side}" + (f"; {note}" if note else "")))
    return checks


def data_from_scenario(scenario: Any) -> tuple[str, dict[str, Any]]:
    """(problem, data) of a validated scenario (sim.scenario.Scenario), for check_answers."""
    ctrl = scenario.controller
    kind = scenario.exercise.answers  # the exercise's problem here (sim.exercises)
    if kind is None:
        raise ScenarioError(f"no answers can be checked for controller {ctrl.type!r}", key="answers")
    q = scenario.initial.q
    qdot = scenario.initial.qdot
    if kind == "ex1":
        return kind, {"params": scenario.params, "q": q,
                      "pdot_d": task.pdot_d if (task := scenario.section("task")) else (0.0, 0.0)}
    if kind == "ex2":
        n = len(q) if q is not None else 0
        return kind, {"q0": q, "qdot0": qdot if qdot is not None else [0.0] * n, "T": ctrl.T,
                      "A_max": getattr(ctrl, "A_max", None)}
    return kind, {"params": scenario.params, "T": ctrl.T, "timing": ctrl.timing, "q": q, "qdot": qdot}
