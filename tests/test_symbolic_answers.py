"""Answers (expressions and numbers) against the derivation, or against a run."""

from __future__ import annotations

import pytest

from sim import exercises
from sim.errors import ScenarioError
from sim.params import PRSegmentParams
from sim.scenario import load
from sim.symbolic.answers import check_answers, data_from_scenario
from tests.conftest import SCENARIOS

# Each exercise's problem, from its record (sim/exercises/exN/answers.py).
PROBLEM = {e.name: e.answers_problem() for e in exercises.all_exercises() if e.answers}
EX2 = {"q0": [0.3, -0.5, 0.8], "qdot0": [1.6, -1.2, 2.0], "T": 1.5, "A_max": [2.0, 2.0, 2.0]}
EX3 = {"params": PRSegmentParams(), "T": 2.0, "timing": "path_cubic"}


def by_name(checks):
    return {c.name: c for c in checks}


def test_right_expressions_pass_symbolically_and_numerically():
    c = by_name(check_answers(PROBLEM["ex2"], {"q_f": "q0 + T*qdot0/3", "qddot_0": "-2*qdot0/T",
                                      "k": "2*abs(qdot0)/(A_max*T)", "u": "2*qdot0/T*(t/T - 1)"}, EX2))
    assert all(x.passed for x in c.values())
    assert c["answers.q_f"].analytic == pytest.approx([1.1, -1.1, 1.8])
    assert "equal to the derived form" in c["answers.q_f"].note


def test_the_printed_q_f_fails_even_where_it_agrees_numerically():
    """At T = 1 the printed q0 + qdot0/3 has the right value; as a formula it is wrong (E7)."""
    c = check_answers(PROBLEM["ex2"], {"q_f": "q0 + qdot0/3"}, {**EX2, "T": 1.0})[0]
    assert c.error == 0.0 and not c.passed
    assert "qdot0*(T - 1)/3" in c.note


def test_numbers_to_the_digits_given():
    ok = check_answers(PROBLEM["ex3"], {"tau_0": [185.78, 28.65]}, EX3)[0]
    assert ok.passed and ok.tol == pytest.approx(0.005)
    wrong = check_answers(PROBLEM["ex3"], {"tau_0": [189.80, 29.08]}, EX3)[0]  # the q2 cubic's value
    assert not wrong.passed and wrong.error == pytest.approx(4.02, abs=0.01)
    q2 = check_answers(PROBLEM["ex3"], {"tau_0": [189.80, 29.08]}, {**EX3, "timing": "q2_cubic"})[0]
    assert q2.passed
    coarse = check_answers(PROBLEM["ex3"], {"tau_0": [186, 29]}, EX3)[0]  # 0 decimals: within 0.5
    assert coarse.passed and coarse.tol == 0.5
    printed = check_answers(PROBLEM["ex3"], {"vdot_d_0": 1.5297}, EX3)[0]  # E13
    assert not printed.passed


def test_matrix_expressions_and_the_printed_U2_slip():
    m = "m2*d2*cos(q2)"
    c = by_name(check_answers(PROBLEM["ex3"], {"M": [["m1 + m2", m], [m, "I2 + m2*d2**2"]],
                                      "g": ["g0*(m1 + m2)", "g0*m2*cos(q2)"]}, EX3))
    assert c["answers.M"].passed
    assert not c["answers.g"].passed and "d2 - 1" in c["answers.g"].note  # E10


def test_answers_against_a_run():
    run = {"q_f": [1.1 + 2e-7, -1.1, 1.8]}
    ok = check_answers(PROBLEM["ex2"], {"q_f": "q0 + T*qdot0/3"}, EX2, simulated=run)[0]
    assert ok.passed and "vs the run" in ok.note
    far = check_answers(PROBLEM["ex2"], {"q_f": "q0 + T*qdot0/3"}, EX2,
                        simulated={"q_f": [1.2, -1.1, 1.8]})[0]
    assert not far.passed and far.error == pytest.approx(0.1)


@pytest.mark.parametrize(("answers", "message"), [
    ({"qf": "q0"}, "answers.qf: unknown quantity 'qf'"),
    ({"q_f": "q0 + x"}, "answers.q_f: unknown symbol(s) x"),
    ({"q_f": "q0 +* 2"}, "answers.q_f: cannot parse"),
    ({"q_f": "__import__('os')"}, "answers.q_f: unknown symbol(s) __import__"),
    ({"q_f": True}, "answers.q_f: expected an expression"),
    ({"q_f": [1.0, 2.0]}, "answers.q_f: expected shape (3,)"),
])
def test_bad_answers_are_bad_input_naming_the_key(answers, message):
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_answers(PROBLEM["ex2"], answers, EX2)


def test_data_from_the_scenarios():
    problem, data = data_from_scenario(load(SCENARIOS / "ex3.yaml"))
    assert problem is PROBLEM["ex3"]
    assert check_answers(problem, {"tau_0": [185.78, 28.65]}, data)[0].passed
    problem, data = data_from_scenario(load(SCENARIOS / "ex2_planar3r.yaml"))
    assert problem is PROBLEM["ex2"]
    assert check_answers(problem, {"q_f": "q0 + T*qdot0/3"}, data)[0].passed


def test_the_motion_time_comes_from_the_data_not_a_default():
    with pytest.raises(ScenarioError, match="answers: expected the motion time T"):
        check_answers(PROBLEM["ex3"], {"tau_0": [185.78, 28.65]}, {"params": PRSegmentParams()})
    assert check_answers(PROBLEM["ex3"], {"g": ["g0*(m1 + m2)", "g0*m2*d2*cos(q2)"]},
                         {"params": PRSegmentParams()})[0].passed
