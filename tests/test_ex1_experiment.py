"""Exercise 1's experiment beside a short run: the report's reference curve, the answers.

A 10 ms run of each law ([i] and [ii] near the obstacle) is enough: the exam's law at the
recorded states is the law's own command there, and the answers read the first one.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim import diagnosis, runner
from sim.exercises.ex1.exercise import REFERENCE_II
from sim.scenario import load
from tests.conftest import SCENARIOS


@pytest.fixture(scope="module", params=["ex1_i", "ex1_avoid_ii"])
def short_run(request):
    sc = load(SCENARIOS / f"{request.param}.yaml").with_overrides({"duration": 0.01})
    prepared = runner.prepare(sc)
    return prepared.experiment, runner.run(sc).trajectory


def test_the_reference_curve_is_the_exams_law_at_the_recorded_states(short_run):
    e, tr = short_run
    (curve,) = e.reference_curves(tr)
    assert curve.series == "command"
    assert curve.label.startswith("(6)" if e.avoid else "(2)")
    rows = np.searchsorted(tr.t, curve.t)
    assert len(rows) > 1
    # The exam's law ran: its command at each recorded state is the curve's value (to the
    # 1e-6 of the closed forms' task velocity beside the law's).
    np.testing.assert_allclose(curve.values, tr.command[rows], rtol=0, atol=1e-5)
    if e.avoid:  # and not (2)'s: the null-space term is there
        plain = e.terms(tr, rows)["JM_pinv_pdot"]
        assert np.abs(curve.values - plain).max() > 1e-2


def test_the_answers_read_the_first_command(short_run):
    e, tr = short_run
    assert np.abs(tr.command[1] - tr.command[0]).max() > 0  # the two differ
    np.testing.assert_array_equal(e.answer_values(tr)["qdot_r"], tr.command[0])


def test_half_the_null_space_term_is_named_as_the_printed_factor_of_8(short_run):
    e, tr = short_run
    if not e.avoid:
        pytest.skip("law [i] has no null-space term")
    rows = np.searchsorted(tr.t, e.reference_curves(tr)[0].t)
    columns = e.terms(tr, rows)
    half = columns["JM_pinv_pdot"] + 0.5 * columns["nullspace_grad_H"]  # grad H with (8)'s 1/2
    d = diagnosis.fit(REFERENCE_II, half, columns, factors=e.known_factors())
    (term,) = [t for t in d.terms if t.id == "nullspace_grad_H"]
    assert "has an extra factor 0.5 = the factor 1/2 printed in (8), E3" in term.message
