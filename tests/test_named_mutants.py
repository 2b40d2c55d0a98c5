"""The hand-written mutants of tests/named_mutants.py still point at code that exists.

A file moved or a line reworded leaves its mutant with nothing to change: ``make mutate``
then reports an error instead of a verdict, and nobody runs that target on every change.
This holds each mutant to its target here, in the suite, where a move shows at once.
"""

from __future__ import annotations

import pytest

from tests.named_mutants import MUTANTS, ROOT


@pytest.mark.parametrize("mutant", MUTANTS, ids=[m.name for m in MUTANTS])
def test_each_named_mutant_changes_exactly_one_place_and_names_existing_tests(mutant):
    target = ROOT / mutant.path
    assert target.is_file(), f"{mutant.name}: {mutant.path} does not exist"
    assert target.read_text().count(mutant.old) == 1, (
        f"{mutant.name}: the text to mutate is not in {mutant.path} exactly once")
    assert mutant.new != mutant.old
    for test in mutant.tests:
        path, _, name = test.partition("::")
        assert (ROOT / path).is_file(), f"{mutant.name}: no test file {path}"
        if name:
            assert f"def {name.split('[')[0]}(" in (ROOT / path).read_text(), (
                f"{mutant.name}: no test {name} in {path}")
