"""Gradescope's results.json: its published format, points that add up, hidden results hidden."""

from __future__ import annotations

import json
import math
import textwrap

import jsonschema
import pytest
import yaml

from sim.errors import ScenarioError
from sim.grading.grade import Grade, Variant
from sim.grading.gradescope import gradescope, weights
from tests.conftest import SCENARIOS, SUBMISSIONS, short_ex3

# Gradescope's autograder results.json, written from its published "Output format"
# (gradescope-autograders.readthedocs.io, Autograder Specifications): every field it
# lists and no other, at the top and per test. The top level has no max_score.
VISIBILITY = {"enum": ["hidden", "after_due_date", "after_published", "visible"]}
FORMAT = {"enum": ["text", "html", "simple_format", "md", "ansi"]}
TEST = {
    "type": "object",
    "properties": {
        "score": {"type": "number"},
        "max_score": {"type": "number"},
        "status": {"enum": ["passed", "failed"]},
        "name": {"type": "string"},
        "name_format": FORMAT,
        "number": {"type": "string"},
        "output": {"type": "string"},
        "output_format": FORMAT,
        "tags": {"type": "array", "items": {"type": "string"}},
        "visibility": VISIBILITY,
        "extra_data": {"type": "object"},
    },
    "additionalProperties": False,
}
SCHEMA = {
    "type": "object",
    "properties": {
        "score": {"type": "number"},
        "execution_time": {"type": "number"},
        "output": {"type": "string"},
        "output_format": FORMAT,
        "test_output_format": FORMAT,
        "test_name_format": FORMAT,
        "visibility": VISIBILITY,
        "stdout_visibility": VISIBILITY,
        "extra_data": {"type": "object"},
        "tests": {"type": "array", "items": TEST},
        "leaderboard": {"type": "array", "items": {
            "type": "object", "required": ["name", "value"],
            "properties": {"name": {"type": "string"}, "value": {"type": ["number", "string"]},
                           "order": {"enum": ["asc", "desc"]}},
            "additionalProperties": False,
        }},
    },
    "anyOf": [{"required": ["score"]}, {"required": ["tests"]}],
    "additionalProperties": False,
}

EX3 = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
KINDS = {"q_0": "model", "M_q0": "model", "lambda_max": "requirement", "p_T": "requirement",
         "tau_0": "design"}


def _variant(index: int, failing: tuple[str, ...] = (), reason: str | None = None,
             grading: dict | None = None) -> Variant:
    data = {**EX3, "description": f"variant {index}'s own"}
    if grading is not None:
        data["grading"] = grading
    if reason is not None:
        return Variant(index, False, {}, reason, data)
    checks = {c: (c not in failing, 2.0 if c in failing else 0.1) for c in KINDS}
    return Variant(index, not failing, checks, None, data, kinds=dict(KINDS))


def _grade(*runs: Variant) -> Grade:
    return Grade("a.py:Law", str(SCENARIOS / "ex3.yaml"), len(runs) - 1, 0, list(runs))


def _consistent(results: dict) -> None:
    jsonschema.validate(results, SCHEMA)
    assert math.isclose(sum(t["score"] for t in results["tests"]), results["score"],
                        abs_tol=1e-9)
    for t in results["tests"]:
        assert 0.0 <= t["score"] <= t["max_score"] + 1e-12
        assert t["status"] == ("passed" if t["score"] >= t["max_score"] else "failed")


def test_the_schema_refuses_what_the_format_does_not_have():
    for bad in ({"score": 1, "max_score": 1},  # no top-level max_score in the format
                {"score": 1, "tests": [{"name": "x", "scor": 1}]},
                {"score": 1, "visibility": "public"},
                {"output": "neither score nor tests"}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, SCHEMA)


def test_only_requirement_and_design_checks_carry_points_and_they_add_up():
    results = gradescope(_grade(_variant(0, ("p_T",)), _variant(1), _variant(2, ("tau_0",))))
    _consistent(results)
    names = [t["name"] for t in results["tests"]]
    assert not any(n.startswith(("q_0", "M_q0")) for n in names)  # model facts: no points
    assert "q_0 (model, no points): passed on 1 of 1" in results["output"]
    by = {t["name"]: t for t in results["tests"]}
    assert by["p_T (the scenario)"]["score"] == 0.0
    assert by["p_T (the scenario)"]["max_score"] == pytest.approx(1 / 3, abs=1e-6)
    assert by["p_T (2 hidden variants)"]["score"] == pytest.approx(2 / 3, abs=1e-6)
    assert by["tau_0 (2 hidden variants)"]["score"] == pytest.approx(1 / 3, abs=1e-6)
    assert sum(t["max_score"] for t in results["tests"]) == pytest.approx(3.0, abs=1e-5)
    assert results["score"] == pytest.approx(3 - 1 / 3 - 1 / 3, abs=1e-5)


def test_a_law_that_fails_every_variant_scores_zero_in_every_test():
    results = gradescope(_grade(_variant(0, reason="law failed"), _variant(1, tuple(KINDS)),
                                _variant(2, reason="timed out")))
    _consistent(results)
    assert results["score"] == 0.0
    assert all(t["score"] == 0.0 for t in results["tests"])


def test_hidden_variants_results_show_only_once_published():
    results = gradescope(_grade(_variant(0), _variant(1, ("p_T",)),
                                _variant(2, reason='the law raised "secret 2"')))
    _consistent(results)
    for t in results["tests"]:
        if t["visibility"] == "visible":
            assert "variant 1" not in t["output"] and "variant 2" not in t["output"]
            assert "hidden" not in t["name"]
        else:
            assert t["visibility"] == "after_published"
    assert "secret 2" not in results["output"] and "variant 1" not in results["output"]
    hidden = [t for t in results["tests"] if t["visibility"] != "visible"]
    assert any("secret 2" in t["output"] for t in hidden)  # shown when published
    assert any("variant 1's own" in t["output"] for t in hidden)  # with its description
    assert results["visibility"] == "visible"
    hidden_score = gradescope(_grade(_variant(0, grading={"visibility": "after_published"}),
                                     _variant(1)))
    assert hidden_score["visibility"] == "after_published"


def test_a_rubric_sets_the_points_per_check():
    rubric = {"weights": {"p_T": 3, "tau_0": 0}}
    g = _grade(_variant(0, grading=rubric), _variant(1, ("p_T",), grading=rubric))
    assert weights(g) == {"lambda_max": 1.0, "p_T": 3.0}
    results = gradescope(g)
    _consistent(results)
    assert sum(t["max_score"] for t in results["tests"]) == pytest.approx(4.0)
    assert results["score"] == pytest.approx(1.0 + 1.5)
    assert not any(t["name"].startswith("tau_0") for t in results["tests"])


def test_a_rubric_keeps_its_maximum_when_no_variant_ran():
    rubric = {"weights": {"p_T": 2, "lambda_max": 1}}
    results = gradescope(_grade(_variant(0, reason="crashed", grading=rubric),
                                _variant(1, reason="crashed", grading=rubric)))
    _consistent(results)
    assert sum(t["max_score"] for t in results["tests"]) == pytest.approx(3.0)
    assert results["score"] == 0.0


@pytest.mark.parametrize("rubric, key", [
    ({"weights": {"p_t": 1}}, "grading.weights.p_t"),  # a typo
    ({"weights": {"q_0": 1}}, "grading.weights.q_0"),  # a model fact
])
def test_a_bad_rubric_is_refused_naming_its_key(rubric, key):
    with pytest.raises(ScenarioError) as err:
        gradescope(_grade(_variant(0, grading=rubric), _variant(1, grading=rubric)))
    assert key in str(err.value) and "ex3.yaml" in str(err.value)


# --- through the command ------------------------------------------------------------------


def test_grade_writes_results_that_validate_and_add_up(cli, tmp_path):
    # Exercise 3 at T = 0.2 s (conftest.short_ex3): the law fails lambda_max there as on
    # the exam's run, and passes other checks (the score is a part of the points).
    law = str(SUBMISSIONS / "forgot_velocity_term.py") + ":Law"
    r = cli("grade", law, "--scenario", short_ex3(tmp_path), "--n", "1",
            "--gradescope", tmp_path / "results.json")
    assert r.code == 1
    results = json.loads((tmp_path / "results.json").read_text())
    _consistent(results)
    by = {t["name"]: t for t in results["tests"]}
    assert by["lambda_max (the scenario)"]["status"] == "failed"
    assert by["lambda_max (1 hidden variant)"]["visibility"] == "after_published"
    assert not any(t["name"].startswith(("q_0", "M_q0", "g_q0")) for t in results["tests"])
    for name in ("q_0", "M_q0", "g_q0"):
        assert f"{name} (model, no points)" in results["output"]
    assert 0 < results["score"] < sum(t["max_score"] for t in results["tests"])


def test_a_bad_rubric_through_the_command_is_bad_input_and_writes_nothing(cli, tmp_path,
                                                                         write_scenario):
    # Exercise 3 at T = 0.2 s (conftest.short_ex3): the rubric is read once the law ran.
    text = short_ex3(tmp_path).read_text() + textwrap.dedent("""
        grading:
          weights: {M_q0: 2}
    """)
    path = write_scenario(text)
    law = str(SUBMISSIONS / "forgot_velocity_term.py") + ":Law"
    r = cli("grade", law, "--scenario", path, "--n", "0", "--gradescope",
            tmp_path / "results.json")
    assert r.code == 2
    assert "grading.weights.M_q0" in r.err and "Traceback" not in r.err
    assert len(r.err.strip().splitlines()) == 1
    assert not (tmp_path / "results.json").exists() and not (tmp_path / "grades").exists()


def test_a_law_that_cannot_be_loaded_gets_results_that_say_why(cli, tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("class Law(:\n")
    r = cli("grade", f"{bad}:Law", "--scenario", SCENARIOS / "ex3.yaml", "--n", "0",
            "--gradescope", tmp_path / "results.json")
    assert r.code == 2 and "SyntaxError" in r.err
    results = json.loads((tmp_path / "results.json").read_text())
    _consistent(results)
    assert results["score"] == 0.0 and "SyntaxError" in results["output"]
    folder = tmp_path / "subs"
    folder.mkdir()
    bad.rename(folder / "bad.py")
    r = cli("grade", folder, "--scenario", SCENARIOS / "ex3.yaml", "--n", "0",
            "--gradescope", tmp_path / "gs")
    assert r.code == 1 and "cannot load" in r.out
    results = json.loads((tmp_path / "gs" / "bad.Law.json").read_text())
    _consistent(results)
    assert results["score"] == 0.0 and "SyntaxError" in results["output"]
