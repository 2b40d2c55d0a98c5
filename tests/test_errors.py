"""The testbed's errors cross a process boundary whole (a pool's or a Ray task's result)."""

from __future__ import annotations

import multiprocessing
import os
import pickle

import pytest

from sim.errors import ScenarioError, SimulationError, TestbedError
from sim.law import LawError
from tests.hostile import leftovers


def _errors() -> list[TestbedError]:
    law = LawError("ValueError: no", where="law.py:12", returned="[nan]", step=4, time=0.004)
    return [ScenarioError("expected 2 numbers, got 3", source="ex3.yaml", key="params.B"),
            SimulationError("the state is not finite", step=7, time=0.0014, joint="q2",
                            warning="BADQACC"),
            law]


@pytest.mark.parametrize("error", _errors(), ids=lambda e: type(e).__name__)
def test_a_pickled_error_is_the_same_error(error):
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is type(error)
    assert str(again) == str(error) and again.args == error.args
    assert again.__dict__ == error.__dict__
    assert again.exit_code == error.exit_code


def _raise_law_error() -> None:
    raise _errors()[2]


def test_an_error_raised_in_a_pool_worker_reaches_the_caller():
    # Unpicklable, it killed the pool's result thread: get() waited for ever. A fork
    # pool: a forkserver (and its resource tracker) would outlive the test, and the
    # grading tests of this worker count the processes left behind.
    with multiprocessing.get_context("fork").Pool(1) as pool:
        with pytest.raises(LawError, match="law failed at step 4") as caught:
            pool.apply_async(_raise_law_error).get(timeout=30)
    assert caught.value.where == "law.py:12" and caught.value.step == 4
    assert leftovers(os.getpid()) == []
