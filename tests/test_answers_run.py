"""A scenario's answers: checked in the run, against the derivation or the user's own law."""

from __future__ import annotations

import pytest
import yaml

from sim import runner
from sim.errors import ScenarioError
from sim.scenario import parse
from tests.conftest import ROOT, SCENARIOS


def _run(name: str, answers: dict, **over) -> runner.Result:
    path = (ROOT / "tests" / "data" / name) if name.endswith("quintic.yaml") else SCENARIOS / name
    data = yaml.safe_load(path.read_text())
    data.update(over, answers=answers)
    if "law" in data["controller"]:
        data["controller"]["law"] = str(ROOT / "tests" / "laws" / "ex2.py") + ":Quintic"
    return runner.run(parse(data, source=str(path)))


def _answers(r: runner.Result) -> dict:
    return {c.name: c for c in r.checks if c.kind == "answer"}


def test_the_exams_answers_pass_and_the_printed_q_f_fails_as_a_formula():
    right = _answers(_run("ex2_planar3r.yaml", {"q_f": "q0 + T*qdot0/3", "qddot_0": "-2*qdot0/T"}))
    assert all(c.passed for c in right.values()) and set(right) == {"answers.q_f",
                                                                     "answers.qddot_0"}
    # The printed (14): right at T = 1 only, so wrong as a formula, even where T = 1.
    wrong = _answers(_run("ex2_planar3r.yaml", {"q_f": "q0 + qdot0/3"},
                          controller={"type": "stop_to_rest", "T": 1.0}))["answers.q_f"]
    assert not wrong.passed and "qdot0*(T - 1)/3" in wrong.note


def test_numbers_are_checked_to_their_digits():
    ok = _answers(_run("ex3.yaml", {"tau_0": [185.78, 28.65]}))["answers.tau_0"]
    assert ok.passed and ok.error < 0.005
    off = _answers(_run("ex3.yaml", {"tau_0": [185.7, 28.65]}))["answers.tau_0"]
    assert not off.passed


def test_with_design_own_the_answers_are_compared_with_the_users_run():
    # The quintic stops in q0 + 2 T qdot0 / 5 with zero initial acceleration: its own
    # answers pass against its run, and the cubic's q_f does not.
    own = _answers(_run("ex2_quintic.yaml", {"q_f": "q0 + 2*T*qdot0/5", "qddot_0": [0, 0, 0]}))
    assert all(c.passed for c in own.values()) and "vs the run" in own["answers.q_f"].note
    cubic = _answers(_run("ex2_quintic.yaml", {"q_f": "q0 + T*qdot0/3"}))["answers.q_f"]
    assert not cubic.passed and cubic.error == pytest.approx(0.2, abs=1e-3)  # T qdot0 / 15


@pytest.mark.parametrize(("answers", "says"), [
    ({"tau_zero": [1.0, 2.0]}, "answers.tau_zero: unknown quantity 'tau_zero'"),
    ({"tau_0": "M*F*vdot +"}, "answers.tau_0: unknown symbol(s) F, M, vdot"),
])
def test_a_bad_answer_is_bad_input_before_any_step(answers, says):
    with pytest.raises(ScenarioError) as info:
        _run("ex3.yaml", answers)
    assert str(info.value).startswith(str(SCENARIOS / "ex3.yaml")) and says in str(info.value)


def test_cli_exits_2_on_a_bad_answer(tmp_path, cli):
    text = (SCENARIOS / "ex3.yaml").read_text() + "answers: {tau_0: 'import os'}\n"
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    res = cli("run", path, "--no-log")  # in-process: the status and the one line
    assert res.code == 2 and res.err.count("\n") == 1 and "answers.tau_0" in res.err
