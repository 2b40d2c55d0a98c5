"""The diagnosis of a failing law (sim.diagnosis): the term of the exam's law it differs by.

Each wrong law of tests/laws whose mistake is one term missing, flipped, scaled (or a
known mistake standing in for one) is told that term with its coefficient within 5 %;
the correct laws, laws of another design under ``design: own`` and mistakes that are no
term get none. A deliberately wrong term list makes these tests fail.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim import diagnosis, runner
from sim.diagnosis import Reference, Term, fit, read_coefficient
from sim.errors import SimulationError
from sim.exercises.ex3 import exercise as ex3
from tests.conftest import ROOT, SCENARIOS, SUBMISSIONS

LAWS = ROOT / "tests" / "laws"
# Exercise 3 over T = 0.5 s: the same law and terms, a quarter of the steps (Euler's
# drift then fails p_T of a correct law too: its runs keep the exam's T).
EX3_SHORT = {"controller.T": 0.5, "duration": 0.5}


def spec(module: str, cls: str) -> str:
    return f"{LAWS / module}.py:{cls}"


def run(scenario: str, module: str, cls: str, *, short: bool = True, **over) -> runner.Result:
    overrides = dict(EX3_SHORT) if scenario == "ex3" and short else {}
    overrides.update(over)
    try:
        return runner.run(SCENARIOS / f"{scenario}.yaml", law=spec(module, cls),
                          overrides=overrides or None)
    except SimulationError as exc:
        assert exc.result is not None
        return exc.result


def named(result: runner.Result) -> dict[str, float]:
    """Term id -> coefficient of the terms the diagnosis names."""
    assert result.diagnosis is not None
    return {t.id: t.coefficient for t in result.diagnosis.terms}


def assert_names(result: runner.Result, expected: dict[str, float]) -> None:
    """The diagnosis names exactly these terms, each coefficient within 5 %."""
    got = named(result)
    assert set(got) == set(expected), (result.diagnosis.message, got)
    for term, c in expected.items():
        assert got[term] == pytest.approx(c, rel=0.05), (term, got)


def _pushes_along_normal() -> float:
    """The force PushesOnTheLine puts along the exam's normal n of AB [N]."""
    A, B = np.array([0.7, 2.0]), np.array([0.5, 1.0])  # scenarios/ex3.yaml
    dx, dy = A - B
    n_law = np.array([dy, -dx]) / np.hypot(dx, dy)
    g = np.array([-1.0 / dx, 1.0 / dy])  # grad k of (18): n = grad k / |grad k|
    return 0.5 * float(n_law @ (g / np.linalg.norm(g)))


# (scenario, module, class, the terms named with their coefficients)
WRONG = [
    ("ex1_i", "ex1", "PlainPseudoinverse", {"JM_pinv_pdot": -1.0, "J_pinv_pdot": 1.0}),
    ("ex1_i", "ex1", "Zero", {"JM_pinv_pdot": -1.0}),
    ("ex1_ii", "ex1", "NoNullSpace", {"nullspace_grad_H": -1.0}),
    ("ex1_ii", "ex1", "HalfGradient", {"nullspace_grad_H": -0.5}),
    ("ex1_avoid_ii", "ex1", "NoNullSpace", {"nullspace_grad_H": -1.0}),
    ("ex2_planar3r", "ex2", "PrintedU", {"M_u": 1 / 1.5 - 1}),  # an extra factor 1/T (E8)
    ("ex2_planar3r", "ex2", "NoGravity", {"g": -1.0}),
    ("ex2_planar3r", "ex2", "Zero", {"M_u": -1.0, "c": -1.0, "g": -1.0}),
    ("ex2_rpr", "ex2", "Zero", {"M_u": -1.0, "c": -1.0}),  # g = 0 in the plane
    ("ex3", "ex3", "FlippedVelocityTerm", {"ME_Adot_qdot": -2.0}),
    ("ex3", "ex3", "NoBias", {"c": -1.0, "g": -1.0}),
    ("ex3", "ex3", "Zero", {"MF_vdot_d": -1.0, "c": -1.0, "g": -1.0, "ME_Adot_qdot": -1.0}),
    ("ex3", "ex3", "PrintedF", {"MF_vdot_d": -1.0, "MF_printed_vdot_d": 1.0}),
    ("ex3", "ex3", "PrintedVdot", {"MF_vdot_d": -1.0, "M_F_sddot_d": 1.0}),
    ("ex3", "ex3", "PushesOnTheLine", {"AT_lambda": _pushes_along_normal()}),
]

_RUNS: dict[tuple[str, str, str], runner.Result] = {}


def cached(scenario: str, module: str, cls: str) -> runner.Result:
    key = (scenario, module, cls)
    if key not in _RUNS:
        _RUNS[key] = run(scenario, module, cls)
    return _RUNS[key]


@pytest.mark.parametrize(("scenario", "module", "cls", "expected"), WRONG,
                         ids=[f"{m}.{c}@{s}" for s, m, c, _ in WRONG])
def test_a_law_whose_mistake_is_a_term_is_told_that_term(scenario, module, cls, expected):
    r = cached(scenario, module, cls)
    assert not r.passed and r.failed_checks
    assert_names(r, expected)
    d = r.diagnosis
    assert d.explained is not None and d.explained >= diagnosis.MIN_EXPLAINED
    assert d.reference == {"ex1_i": "(2)", "ex1_ii": "(6)", "ex1_avoid_ii": "(6)"}.get(
        scenario, {"ex2": "(10)", "ex3": "(25)"}.get(module))


def test_the_printed_law_of_exercise_3_is_named_as_the_printed_law():
    r = runner.run(SCENARIOS / "ex3_as_printed.yaml", overrides=EX3_SHORT)
    assert r.as_expected or set(r.failed_checks) >= set(r.scenario.expected_failures)
    assert_names(r, {"MF_vdot_d": -1.0, "MF_printed_sddot_d": 1.0})
    assert "the law (25) as printed" in r.diagnosis.terms[1].message


def test_the_sentence_reads_the_coefficient_in_the_exams_terms():
    flipped_run = cached("ex3", "ex3", "FlippedVelocityTerm")
    assert "lambda_max" in flipped_run.failed_checks  # the issue's example: 0.136 N at T = 2 s
    flipped = flipped_run.diagnosis.terms[0]
    assert flipped.message == ("the term -M E Adot qdot of (25) has its sign flipped: the law "
                               "has +M E Adot qdot (coefficient -2)")
    missing = {t.id: t.message for t in cached("ex3", "ex3", "NoBias").diagnosis.terms}
    assert missing["g"].startswith("the term g(q) of (25) is missing")
    half = cached("ex1_ii", "ex1", "HalfGradient").diagnosis.terms[0]
    assert "has an extra factor 0.5 = the factor 1/2 printed in (8), E3" in half.message
    printed = cached("ex2_planar3r", "ex2", "PrintedU").diagnosis.terms[0]
    assert "extra factor 0.667 = 1/T (T = 1.5 s): u as printed in (15)" in printed.message
    plain = {t.id: t.message for t in cached("ex1_i", "ex1", "PlainPseudoinverse").diagnosis.terms}
    assert "replaced by J# pdot: the unweighted pseudoinverse" in plain["JM_pinv_pdot"]


@pytest.mark.parametrize(("scenario", "module", "cls"), [
    ("ex1_i", "ex1", "MinEnergy"), ("ex1_ii", "ex1", "Avoid"), ("ex2_planar3r", "ex2", "Cubic"),
    ("ex3", "ex3", "Constrained")])
def test_a_correct_law_gets_no_term(scenario, module, cls):
    r = run(scenario, module, cls, short=False)
    assert r.passed and r.diagnosis is None and r.as_dict()["diagnosis"] is None
    # Asked anyway, the fit finds the commands equal to the exam's law.
    p = runner.prepare(r.scenario, law=spec(module, cls))
    d = diagnosis.diagnose(p.experiment, r.trajectory, r.scenario)
    assert d.terms == ()


def test_design_own_is_not_compared_with_the_exams_law():
    own = run("ex2_planar3r", "ex2", "Quintic", design="own")
    assert own.passed and own.diagnosis is None
    wrong = run("ex2_planar3r", "ex2", "Stretched", design="own")
    assert not wrong.passed
    assert wrong.diagnosis.terms == () and wrong.diagnosis.explained is None
    assert wrong.diagnosis.message.startswith("design: own: the law is of its own design")
    assert "(10)" in wrong.diagnosis.message


@pytest.mark.parametrize(("scenario", "module", "cls"), [
    ("ex2_planar3r", "ex2", "Stretched"), ("ex2_rpr_scaled", "ex2", "PrintedK")])
def test_a_mistake_that_is_no_term_is_not_guessed(scenario, module, cls):
    d = run(scenario, module, cls).diagnosis
    assert d.terms == () and d.explained < diagnosis.MIN_EXPLAINED
    assert "explain only" in d.message and "no term is named" in d.message


def test_a_student_law_of_another_form_is_not_given_a_blend_of_terms():
    # qddot_d = J^-1 u sddot_d, missing Jdot qdot: no term of (25), though a blend of the
    # velocity terms explains 99 % of it (the sparsest fit names none).
    r = runner.run(SCENARIOS / "ex3.yaml", law=f"{SUBMISSIONS}/forgot_velocity_term.py:Law",
                   overrides=EX3_SHORT)
    assert not r.passed and r.diagnosis.terms == ()


def test_a_run_that_stopped_is_diagnosed_on_what_was_recorded():
    r = run("ex3", "ex3", "NoBiasRaisesLater")
    assert r.failure is not None and r.failure["law"]
    n = r.trajectory.n_steps
    assert 0 < n < r.scenario.n_steps
    assert_names(r, {"c": -1.0, "g": -1.0})
    assert f"on the {n} step(s) recorded before the run stopped" in r.diagnosis.message


def test_the_diagnosis_never_changes_a_check():
    law = spec("ex3", "NoBias")
    a = runner.run(SCENARIOS / "ex3.yaml", law=law, overrides=EX3_SHORT)
    b = runner.run(SCENARIOS / "ex3.yaml", law=law, overrides=EX3_SHORT, diagnosis=False)
    assert b.diagnosis is None and a.diagnosis is not None
    da, db = a.as_dict(), b.as_dict()
    da.pop("diagnosis"), db.pop("diagnosis")
    assert da == db


def test_run_json_carries_the_diagnosis_and_the_table_prints_it_under_the_checks(cli):
    law = spec("ex3", "FlippedVelocityTerm")
    scenario = SCENARIOS / "ex3.yaml"
    res = cli("run", scenario, "--law", law, "--json", "--no-log")
    assert res.code == 1
    d = json.loads(res.out)["diagnosis"]
    assert d["reference"] == "(25)" and d["explained"] > 0.999
    assert [t["id"] for t in d["terms"]] == ["ME_Adot_qdot"]
    assert d["terms"][0]["coefficient"] == pytest.approx(-2.0, rel=0.05)
    assert "sign flipped" in d["terms"][0]["message"]
    text = cli("run", scenario, "--law", law, "--no-log").out.splitlines()
    header = next(i for i, line in enumerate(text) if line.startswith("check "))
    assert text[header].split() == ["check", "pass", "kind", "analytic", "simulated", "error",
                                    "tol", "margin", "unit", "measures"]
    rows = text[header + 2:]
    verdicts = [line.split()[1] for line in rows if line.split()[1] in ("yes", "NO")]
    assert "NO" in verdicts and verdicts == sorted(verdicts, key=lambda v: v != "NO")
    lambda_row = next(line for line in rows if line.startswith("lambda_max "))
    assert " N " in lambda_row and "max |normal force at P|" in lambda_row
    advice = text.index(next(line for line in text if line.startswith("diagnosis")))
    assert advice > header and text[advice + 1].startswith("  - ME_Adot_qdot: the term")


# --- the fit on its own -----------------------------------------------------------


REF = Reference("(X)", (Term("a", "A"), Term("b", "-B"),
                        Term("m", "A'", mistake="A' in place of A", replaces="a")))


def _columns(rng: np.random.Generator, n: int = 50) -> dict[str, np.ndarray]:
    return {k: rng.normal(size=(n, 2)) for k in ("a", "b", "m")}


@pytest.mark.parametrize(("law", "expected"), [
    ({"a": 0.0, "b": 1.0}, {"a": -1.0}),
    ({"a": 1.0, "b": -1.0}, {"b": -2.0}),
    ({"a": 3.0, "b": 1.0}, {"a": 2.0}),
    ({"a": 0.0, "b": 1.0, "m": 1.0}, {"a": -1.0, "m": 1.0}),
])
def test_fit_recovers_the_coefficients(law, expected):
    cols = _columns(np.random.default_rng(1))
    command = sum(w * cols[k] for k, w in law.items())
    d = fit(REF, command, cols)
    assert {t.id: t.coefficient for t in d.terms} == pytest.approx(expected, rel=1e-9)
    assert d.explained == pytest.approx(1.0)


def test_fit_of_the_law_itself_and_of_noise():
    rng = np.random.default_rng(2)
    cols = _columns(rng)
    exact = fit(REF, cols["a"] + cols["b"], cols)
    assert exact.terms == () and "equal (X)" in exact.message
    noise = fit(REF, cols["a"] + cols["b"] + rng.normal(size=(50, 2)), cols)
    assert noise.terms == () and "explain only" in noise.message


def test_fit_refuses_a_term_list_that_does_not_match():
    cols = _columns(np.random.default_rng(3))
    with pytest.raises(ValueError, match="expected the terms"):
        fit(REF, cols["a"], {"a": cols["a"], "b": cols["b"]})
    with pytest.raises(ValueError, match="replaces 'z'"):
        Reference("(Y)", (Term("a", "A"), Term("m", "M", mistake="x", replaces="z")))


def test_reading_a_coefficient():
    t = Term("g", "g(q)")
    assert "is missing" in read_coefficient(t, -1.02, "(1)")
    assert "sign flipped: the law has -g(q)" in read_coefficient(t, -1.97, "(1)")
    assert "extra factor 3" in read_coefficient(t, 2.0, "(1)")
    assert "extra factor 0.8" in read_coefficient(t, -0.2, "(1)")
    named = read_coefficient(t, -0.52, "(1)", factors=[(0.5, "half of it")])
    assert "extra factor 0.48 = half of it" in named
    assert "= half" not in read_coefficient(t, -0.3, "(1)", factors=[(0.5, "half of it")])


# --- proven by breaking: a wrong term list makes the tests above fail ----------------


def test_a_wrong_term_list_fails_these_tests(monkeypatch):
    def wrong_sign(self, traj, rows):
        out = original(self, traj, rows)
        out["ME_Adot_qdot"] = -out["ME_Adot_qdot"]  # + M E Adot qdot: not (25)'s sign
        return out

    original = ex3.Experiment.terms
    monkeypatch.setattr(ex3.Experiment, "terms", wrong_sign)
    flipped = run("ex3", "ex3", "FlippedVelocityTerm")
    with pytest.raises(AssertionError):
        assert_names(flipped, {"ME_Adot_qdot": -2.0})
    # And the correct law would be blamed for a term it has right.
    p = runner.prepare(flipped.scenario, law=spec("ex3", "Constrained"))
    traj = runner.run(flipped.scenario, law=spec("ex3", "Constrained")).trajectory
    assert [t.id for t in diagnosis.diagnose(p.experiment, traj, flipped.scenario).terms] \
        == ["ME_Adot_qdot"]


def test_every_check_of_the_exams_exercises_states_its_unit():
    for key in [("ex1_avoid_ii", "ex1", "NoNullSpace"), ("ex1_i", "ex1", "Zero"),
                ("ex2_planar3r", "ex2", "Zero"), ("ex2_rpr", "ex2", "Zero"), ("ex3", "ex3", "Zero")]:
        r = cached(*key)
        assert r.checks and all(c.unit for c in r.checks), [c.name for c in r.checks if not c.unit]
    units = {c.name: c.unit for c in cached("ex2_rpr", "ex2", "Zero").checks}
    assert units["q_f"] == "rad, m, rad" and units["rest_drift"] == "rad | m"


def test_the_docs_example_runs_as_written():
    text = (ROOT / "docs" / "reading-a-verdict.md").read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```python\n")[1:]]
    assert blocks
    for code in blocks:
        exec(compile(code, "docs/reading-a-verdict.md", "exec"), {"__name__": "docs"})
