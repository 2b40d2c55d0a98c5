"""Every erratum as a computed difference: nonzero where the errata say wrong, zero elsewhere."""

from __future__ import annotations

import pytest

from sim.errata import ERRATA
from sim.symbolic import printed


@pytest.fixture(scope="module")
def FACTS(symbolic_cache):
    return printed.by_key()


def test_every_erratum_is_shown_by_a_nonzero_difference(FACTS):
    assert FACTS
    evidence = printed.errata_facts()
    for erratum in ERRATA:
        facts = evidence.get(erratum.id)
        assert facts, f"{erratum.id} has no computed fact"
        for f in facts:
            assert not f.zero, f"{erratum.id}: {f.key} is printed right"
            assert f.vanishes


def test_every_formula_the_errata_call_right_has_zero_difference(FACTS):
    right = [f for f in FACTS.values() if not f.errata]
    assert len(right) == 38
    assert [f.key for f in right if not f.zero] == []


@pytest.mark.parametrize(("key", "where"), [
    ("12", "vanishes for T = 1"),  # E5
    ("13", "vanishes for T = 1"),  # E6
    ("14 q_f", "vanishes for T = 1"),  # E7
    ("14 qddot_0", "vanishes for T = 1"),  # E7
    ("15", "vanishes for T = 1"),  # E8
    ("16", "vanishes for A_max = 2*Abs(qdot0)"),  # E9
    ("U2", "vanishes for d2 = 1"),  # E10
    ("q0", "vanishes for L = 1 or L = Abs(xA)"),  # T1
    ("v_p", "vanishes for l2 = l1, q3 = q2"),  # E2
    ("3", "vanishes only where sin(q1) - sin(q2) = 0"),  # E1
    ("8", "derived - printed = (1/2) derived: vanishes only where the derived form does"),  # E3
])
def test_where_each_difference_vanishes(FACTS, key, where):
    assert FACTS[key].vanishes == where


def test_E1_is_the_one_entry_of_J(FACTS):
    (label, p, d, x), = FACTS["3"].entries()
    assert label == "[1,2]" and str(p) == "-sin(q2)" and str(d) == "-sin(q1)"


def test_E12_and_T2_are_the_bracket_of_Adot_where_F_s_belongs(FACTS):
    mf = FACTS["25 MF"]
    assert [e[0] for e in mf.entries()] == ["[1]", "[2]"]
    assert "= 0" in FACTS["23 FtMEAdotF"].vanishes and "or" in FACTS["23 FtMEAdotF"].vanishes


@pytest.mark.parametrize(("key", "erratum"), [("7", "E4"), ("b", "E4"), ("F(q0)", "E11"),
                                             ("vdot_d(0) value", "E13")])
def test_numeric_errata_differ_and_their_alternative_reproduces_the_printed_digits(FACTS, key, erratum):
    f = FACTS[key]
    assert erratum in f.errata and f.numeric and not f.zero
    assert f.alternative_matches(), f.vanishes
    assert "reproduces the printed digits" in f.vanishes


def test_numeric_differences_at_the_exams_data(FACTS):
    assert FACTS["7"].difference[0] == pytest.approx(0.09142 - 0.0911, abs=1e-5)  # E4
    assert FACTS["F(q0)"].difference.tolist() == pytest.approx([-8.5407, 0.0], abs=1e-4)  # E11
    assert FACTS["vdot_d(0) value"].derived[0] == pytest.approx(0.4201, abs=5e-5)  # E13
    assert FACTS["26"].derived.tolist() == pytest.approx([185.78, 28.65], abs=0.005)  # E14
    assert FACTS["26"].printed.tolist() == pytest.approx([381.03, 61.15], abs=0.005)


def test_a_printed_formula_with_a_slip_is_caught(FACTS):
    """The comparison is not vacuous: a sign flipped in a right formula shows."""
    f = FACTS["4"]
    wrong = f.printed.copy()
    wrong[0, 1] = -wrong[0, 1]
    fact = printed._symbolic("4", 1, "M with m12 negated", (), wrong, f.derived, gens=[])
    assert not fact.zero and [e[0] for e in fact.entries()] == ["[1,2]"]


def test_reduced_dynamics_multiplier_and_law_agree_with_the_kkt_system(FACTS):
    for key in ("23", "24", "25"):
        f = FACTS[key]
        assert f.sampled == 200 and f.zero and float(f.difference) < 1e-12


def test_the_kkt_comparison_catches_a_wrong_F():
    from sim.symbolic import derive

    d = derive("pr_segment")
    F_wrong = d["F"].copy()
    F_wrong[0] = -F_wrong[0]  # the sign of the printed number F(q0) (E11)
    facts = printed._kkt_facts(d, d["M"], d["c"], d["g"], d["A"], d["Adot"], d["E"], F_wrong,
                               d["D"], n_points=5)
    assert [f.zero for f in facts] == [False, False, False]
