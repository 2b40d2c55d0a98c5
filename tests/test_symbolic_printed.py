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


# --- the on-disk cache of the facts and of their images -----------------------------------


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch, FACTS):
    """An empty cache folder, the in-process memo cleared, the facts' computation counted.

    The computation returns the session's facts (computed once by FACTS): what is under
    test is when it runs, not what it gives.
    """
    computed = list(printed.facts())
    calls = []

    def compute():
        calls.append(1)
        return tuple(computed)

    monkeypatch.setenv("TESTBED_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(printed, "compute_facts", compute)
    printed.facts.cache_clear()
    yield calls
    printed.facts.cache_clear()  # the next caller reads the session's cache folder


def test_a_second_process_reads_the_facts_from_disk(fresh_cache):
    first = printed.facts()
    assert fresh_cache == [1] and printed.facts_path().is_file()
    printed.facts.cache_clear()  # as a new process: the memo is empty, the file is there
    second = printed.facts()
    assert fresh_cache == [1]  # not computed again
    assert [_exact(f) for f in second] == [_exact(f) for f in first]


def _exact(f):
    """Every field of a fact, the expressions in full (srepr: the same tree, not just equal)."""
    import sympy as sp

    forms = (f.printed, f.derived, f.difference)
    shown = [repr(x.tolist()) if hasattr(x, "tolist") and not isinstance(x, sp.Basic)
             else sp.srepr(x) for x in forms]
    return (f.key, f.exercise, f.title, f.errata, f.zero, f.vanishes, f.numeric,
            repr(f.printed_text), repr(f.alternative), f.sampled, *shown)


def test_a_broken_cache_entry_is_computed_anew(fresh_cache):
    path = printed.facts_path()
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a pickle")
    assert len(printed.facts()) == len(printed.compute_facts())
    assert len(fresh_cache) == 2  # the entry was refused, the facts computed
    printed.facts.cache_clear()
    printed.facts()
    assert len(fresh_cache) == 2  # and the rewritten entry is read


def test_the_facts_key_follows_the_code_and_the_data(monkeypatch):
    seen = {}

    def capture(files, extra):
        seen["files"], seen["extra"] = [p.name for p in files], extra
        return "k"

    monkeypatch.setattr(printed.disk_cache, "source_key", capture)
    printed.facts_key()
    for name in ("printed.py", "derive.py", "rest_plan_derivation.py", "params.py", "pr_segment.py"):
        assert name in seen["files"]
    assert any(e.startswith("rpr:") for e in seen["extra"])  # the descriptions' digests


def test_source_key_changes_with_any_file_or_string(tmp_path):
    from sim.symbolic import cache

    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    k = cache.source_key([a, b], ["v1"])
    assert cache.source_key([a, b], ["v2"]) != k
    a.write_text("x = 2\n")
    assert cache.source_key([a, b], ["v1"]) != k


def test_a_second_report_copies_the_errata_images(fresh_cache, tmp_path, monkeypatch):
    import sim.errata
    from sim.symbolic import report

    # Two errata, three images (E4 has two facts): drawing each costs about a second.
    monkeypatch.setattr(sim.errata, "ERRATA", tuple(e for e in ERRATA if e.id in ("E3", "E4")))
    first = report.errata_section(tmp_path / "one")
    assert len(first) == 3 and all(p.stat().st_size > 0 for _, _, p in first)

    def no_drawing(*args, **kwargs):
        raise AssertionError("drew an image the cache holds")

    monkeypatch.setattr(report, "formula_image", no_drawing)
    second = report.errata_section(tmp_path / "two")
    assert [(e, t, p.name) for e, t, p in second] == [(e, t, p.name) for e, t, p in first]
    assert all(p2.read_bytes() == p1.read_bytes()
               for (_, _, p1), (_, _, p2) in zip(first, second, strict=True))
