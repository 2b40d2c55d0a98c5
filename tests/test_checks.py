"""sim.checks: comparisons and bounds, their verdicts and margins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.checks import KINDS, at_least, below, check_cells, checks_markdown, compare, not_above


def test_compare_is_the_max_entry_error_against_the_tolerance():
    c = compare("x", [1.0, 2.0], [1.0, 2.0 + 1e-3], 1e-3, kind="design")
    assert c.passed and c.error == pytest.approx(1e-3) and c.relation == "=" and c.margin is None
    assert not compare("x", [1.0, 2.0], [1.0, 2.0 + 2e-3], 1e-3).passed
    c = compare("x", 1.0, math.nan, 1.0)
    assert not c.passed and c.error == math.inf  # one side non-finite: an infinite error
    empty = compare("x", [], [], 0.0)
    assert empty.passed and empty.error == 0.0
    with pytest.raises(ValueError, match="shape"):
        compare("x", [1.0], [1.0, 2.0], 1.0)


@pytest.mark.parametrize(("value", "passed", "error", "margin"), [
    (0.004, True, 0.0, 0.006), (0.01, True, 0.0, 0.0), (0.013, False, 0.003, -0.003)])
def test_not_above_shows_the_bound_the_excess_and_the_margin(value, passed, error, margin):
    c = not_above("lambda_max", value, 0.01)
    assert (c.analytic, c.simulated, c.relation, c.tol) == (0.01, value, "<=", 0.0)
    assert c.passed is passed
    assert c.error == pytest.approx(error) and c.margin == pytest.approx(margin)


@pytest.mark.parametrize(("value", "passed", "margin"), [
    (0.045, True, 0.044), (0.001, True, 0.0), (0.0005, False, -0.0005), (0.0, False, -0.001)])
def test_at_least_needs_the_stated_margin(value, passed, margin):
    # "clear" needs a positive clearance margin: touching (0) is not clear.
    c = at_least("min_clearance", value, 0.001)
    assert c.passed is passed and c.margin == pytest.approx(margin) and c.relation == ">="
    assert c.error == pytest.approx(max(0.0, -margin))


def test_below_is_strict_and_non_finite_values_fail():
    assert below("h", -0.01, 0.0).passed and not below("h", 0.0, 0.0).passed
    for f in (not_above, at_least, below):
        c = f("x", math.nan, 0.0)
        assert not c.passed and c.error == math.inf and c.as_dict()["margin"] is None


def test_every_check_has_a_known_kind_and_reaches_json():
    c = not_above("x", 1.0, 2.0, kind="model")
    assert set(KINDS) == {"requirement", "design", "model", "answer"}
    d = c.as_dict()
    assert (d["kind"], d["relation"], d["margin"]) == ("model", "<=", 1.0)
    assert np.isfinite(d["error"])


def test_the_table_shows_a_bounds_relation_and_margin_and_a_comparisons_tolerance():
    bound = not_above("lambda_max", 0.004, 0.01, note="N")
    assert check_cells(bound) == ["lambda_max", "requirement", "<= 0.01", "0.004", "0", "-",
                                  "0.006", "yes"]
    comparison = compare("q_f", [1.0, 2.0], [1.0, 2.5], 1e-3, kind="design")
    assert check_cells(comparison) == ["q_f", "design", "[1, 2]", "[1, 2.5]", "0.5", "0.001", "-",
                                       "NO"]
    broken = compare("x", 1.0, math.nan, 1.0)
    assert check_cells(broken)[4] == "inf" and broken.as_dict()["error"] is None
    for c in (bound, comparison, broken):  # the JSON object gives the same row
        assert check_cells(c.as_dict()) == check_cells(c)
    assert bound.as_dict()["note"] == "N"
    assert checks_markdown([bound]).splitlines()[2] == "| " + " | ".join(check_cells(bound)) + " |"


def test_json_has_a_note_and_a_unit_only_when_given_and_keeps_the_values_shape():
    d = compare("x", 1.0, 1.0, 0.0).as_dict()
    assert "note" not in d and "unit" not in d
    d = compare("x", 1.0, 1.0, 0.0, note="eq. (7)", unit="m").as_dict()
    assert (d["note"], d["unit"]) == ("eq. (7)", "m")
    # A number stays a number, a vector of one entry a list.
    scalar, vector = compare("x", 2.0, 2.5, 1.0), compare("x", [2.0], [2.5], 1.0)
    assert type(scalar.analytic) is float and scalar.simulated == 2.5
    assert vector.analytic == [2.0] and vector.simulated == [2.5]
    assert check_cells(scalar)[2:4] == ["2", "2.5"] and check_cells(vector)[2:4] == ["[2]", "[2.5]"]
