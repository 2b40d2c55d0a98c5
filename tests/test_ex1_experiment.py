"""Exercise 1's experiment beside a short run: the report's reference curve, the answers.

A 10 ms run of each law ([i] and [ii] near the obstacle) is enough: the exam's law at the
recorded states is the law's own command there, and the answers read the first one.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim import runner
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
