"""A student's answers, checked against the derived quantities (or against a run).

``check_answers(problem, {"q_f": "q0 + T*qdot0/3", "qddot_0": "-2*qdot0/T"}, data)`` returns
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

Each exercise states its problem (its record's ``answers``, an :class:`Answers`: the
quantities an answer may name, how to build the :class:`Problem`, and the data of a
scenario), beside its experiment: sim/exercises/ex1/answers.py (the RPR), ex2/answers.py
(per joint), ex3/answers.py (the PR on AB). A robot of the derivation's descriptions
gets its derived quantities from :func:`robot_problem`.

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
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp
from sympy.parsing.sympy_parser import parse_expr, standard_transformations

from sim.checks import Check
from sim.errors import ScenarioError
from sim.symbolic import Functions, derive, functions
from sim.symbolic.printed import simplify_difference

if TYPE_CHECKING:
    from sim.scenario import Scenario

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


@dataclass(frozen=True)
class Answers:
    """What an exercise's record names for its scenarios' ``answers:`` (sim.exercises).

    Attributes:
        quantities: the names an answer may use.
        problem: () -> its Problem (built when a scenario has answers: sympy, derivations).
        data: scenario -> the values the answers are evaluated at.
    """

    quantities: tuple[str, ...]
    problem: Callable[[], Problem]
    data: Callable[[Any], dict[str, Any]]


State = Callable[[Mapping[str, Any]], tuple[np.ndarray, np.ndarray, Any]]  # data -> q, qdot, params


def motion_time(data: Mapping[str, Any]) -> float:
    """The controller's motion time T [s] from the data (no default: it is the scenario's)."""
    if data.get("T") is None:
        raise ScenarioError("expected the motion time T in the data of the answers", key="answers")
    return float(data["T"])


def robot_problem(model: str, names: tuple[str, ...], *, timed: bool = False,
                  default_q: Callable[[Functions, Any], np.ndarray] | None = None,
                  extra: Callable[[State, Functions], dict[str, Known]] | None = None) -> Problem:
    """The problem of robot ``model`` of the derivation (sim.symbolic): its quantities ``names``.

    Args:
        model: the robot's description.
        names: derived quantities (of the Derivation) an answer may name.
        timed: the motion time T is a symbol of the problem too.
        default_q: (functions, params) -> q where the data give none (default: zeros).
        extra: (state, functions) -> further quantities (``expr`` None: numbers only).
    """
    d = derive(model)
    fns = functions(model)
    s = d.symbols
    table = {x.name: x for x in (*s.q, *s.qdot, *s.params)}
    if timed:
        table["T"] = s.T

    def state(data: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, Any]:
        params = data.get("params")
        if "q" in data and data["q"] is not None:
            q = np.asarray(data["q"], float)
        else:
            q = default_q(fns, params) if default_q is not None else np.zeros(len(s.q))
        qdot = np.asarray(data.get("qdot") if data.get("qdot") is not None else np.zeros(len(s.q)), float)
        return q, qdot, params

    def values(data: Mapping[str, Any], name: str) -> dict[sp.Symbol, Any]:
        q, qdot, params = state(data)
        out: dict[sp.Symbol, Any] = dict(zip(s.q, q, strict=True))
        out.update(zip(s.qdot, qdot, strict=True))
        out.update({table[k]: v for k, v in fns.values(params).items()})
        if "T" in table and data.get("T") is not None:
            out[table["T"]] = motion_time(data)
        return out

    def generic(name: str) -> Known:
        f = fns[name]

        def value(data: Mapping[str, Any]) -> np.ndarray:
            q, qdot, params = state(data)
            args = {"q": q, "qdot": qdot, "T": motion_time(data) if "T" in f.inputs else 0.0}
            return np.asarray(f(*(args[k] for k in f.inputs), params), float)

        return Known(d[name], value)

    quantities = {n: generic(n) for n in names}
    if extra is not None:
        quantities.update(extra(state, fns))
    return Problem(table, quantities, values)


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


def check_answers(problem: Answers, answers: Mapping[str, Any], data: Mapping[str, Any], *,
                  simulated: Mapping[str, Any] | None = None, simulated_tol: float = 1e-6) -> list[Check]:
    """One Check per answer: symbolic and numeric against the derivation, or against a run.

    Args:
        problem: the exercise's Answers (its record's ``answers_problem()``).
        answers: quantity name -> expression (str, nested lists of str) or number(s).
        data: the scenario's values (``problem.data(scenario)``).
        simulated: quantity name -> value from a run; those answers are compared with it.
        simulated_tol: absolute tolerance against ``simulated`` values.

    Raises:
        ScenarioError: unknown quantity, unparsable expression, unknown symbol,
            a value of the wrong shape or type (key ``answers.<name>``).
    """
    p = problem.problem()
    simulated = dict(simulated or {})
    checks = []
    for name, answer in answers.items():
        key = f"answers.{name}"
        if name not in problem.quantities:
            raise ScenarioError(f"unknown quantity {name!r}; expected one of "
                                f"{', '.join(problem.quantities)}", key=key)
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


def data_from_scenario(scenario: Scenario) -> tuple[Answers, dict[str, Any]]:
    """(problem, data) of a validated scenario, for check_answers: its exercise's."""
    problem = scenario.exercise.answers_problem()  # the exercise's (sim.exercises)
    if problem is None:
        raise ScenarioError(f"no answers can be checked for controller {scenario.controller.type!r}",
                            key="answers")
    return problem, problem.data(scenario)
