"""A submission's variants judged on one mujoco.batch (sim.grading.batched_judge).

Its records are those of the per-variant lockstep path (sim.grading.grade.run_lockstep)
and of the in-process runner: the same checks passed and failed, the same reasons, the
errors over tolerance and the trajectories to 1e-12. A variant whose law fails, or whose
episode diverges, fails alone with the loop's reason; a law process that dies fails
every variant it held.
"""

from __future__ import annotations

import re
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim import runner
from sim.batched import commanded
from sim.errors import SimulationError
from sim.grading import batched_judge as bj
from sim.grading import grade as g
from sim.grading import variants
from sim.grading import worker as w
from sim.grading.remote import LawProcess, Limits
from sim.scenario import load
from tests.conftest import LAWS, SCENARIOS, SUBMISSIONS, in_process, short_ex3

FAST = Limits(step=2.0, load=10.0)  # a law call may wait its turn on a loaded machine


@pytest.fixture(autouse=True)
def _private_tmp(tmp_path_factory, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path_factory.mktemp("grade_tmp")))


def _items(scenario: str | Path, n: int, seed: int = 0) -> list[tuple[int, object, dict]]:
    path = SCENARIOS / scenario  # a Path that is absolute stays itself
    drawn = variants.draw(yaml.safe_load(path.read_text()), load(path), n=n, seed=seed)
    return list(zip(range(n + 1), drawn.scenarios, drawn.data, strict=True))


def _both(law: str, items: list, limits: Limits = FAST, lanes: int = 1) -> tuple[list, list]:
    """The batched judge's records (one batch, or two on two lanes) and the per-variant
    lockstep path's, each its own process."""
    with LawProcess(law, limits=limits) as process:
        batched = g.run_variants(process, items, lanes=lanes)
    with LawProcess(law, limits=limits) as process:
        alone = g.run_lockstep(process, items)
    return batched, alone


def _in_process_records(law: str, scenario: Path, n: int) -> list:
    """The records of the in-process runner's runs (conftest.in_process), as a grade's."""
    ends = in_process(scenario, law, n)
    return [g._judged(index, end, data) if isinstance(end, runner.Result) else
            g.Variant(index, False, {}, g._reason(end), data)
            for (index, _, data), end in zip(_items(scenario, n), ends, strict=True)]


def _unplaced(reason: str | None) -> str | None:
    """A reason without the addresses of objects (a law's repr differs from run to run)."""
    return None if reason is None else re.sub(r"0x[0-9a-f]+", "0x...", reason)


def assert_same_records(batched: list, alone: list) -> None:
    """The same verdicts, checks and reasons; each error over tolerance to 1e-12."""
    assert len(batched) == len(alone)
    for a, b in zip(batched, alone, strict=True):
        assert (a.index, a.passed, a.data) == (b.index, b.passed, b.data)
        assert _unplaced(a.reason) == _unplaced(b.reason)
        assert list(a.checks) == list(b.checks), a.index
        assert a.kinds == b.kinds
        for name, (ok, badness) in b.checks.items():
            assert a.checks[name][0] == ok, (a.index, name)
            assert a.checks[name][1] == pytest.approx(badness, rel=1e-12, abs=1e-300), (a.index,
                                                                                     name)


# The exam's exercise 3 for the submissions (the correct one scores 1: every check passed
# through a whole run), its short form (T = 0.2 s, a tenth of the steps) for the other
# laws: there every law fails, the correct one by Euler's drift, and the records of the
# checks it fails must still be the same to 1e-12. Exercise 2's 3R arm at T = 0.3 s keeps
# the exam's verdicts; ex2_rpr_scaled's motion time is set by qdot0 and A_max, not T.
@pytest.mark.parametrize("law, scenario, n", [
    (f"{SUBMISSIONS / 'correct.py'}:Law", "ex3.yaml", 2),
    (f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law", "ex3.yaml", 2),
    (f"{LAWS / 'ex3.py'}:Constrained", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:PrintedF", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:PrintedVdot", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:NoBias", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:PushesOnTheLine", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:FlippedVelocityTerm", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:NoBiasRaisesLater", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex3.py'}:Zero", "short/ex3.yaml", 1),
    (f"{LAWS / 'ex2.py'}:Cubic", "short/ex2_planar3r.yaml", 1),
    (f"{LAWS / 'ex2.py'}:PrintedU", "short/ex2_planar3r.yaml", 1),
    (f"{LAWS / 'ex2.py'}:NoGravity", "short/ex2_planar3r.yaml", 1),
    (f"{LAWS / 'ex2.py'}:Zero", "short/ex2_planar3r.yaml", 1),
    (f"{LAWS / 'ex2.py'}:LastJointFaster", "ex2_rpr_scaled.yaml", 1),
])
def test_batched_records_are_the_per_variant_paths(law, scenario, n, scenario_file):
    # The reference: the in-process runner's records, which are the lockstep path's
    # (tests/test_grading_lockstep.py). A law that raises is compared with the lockstep
    # path itself: its reason comes from the law process, worded (quoted) as it sends it.
    path = scenario_file(scenario)
    items = _items(path, n)
    assert bj.batchable(items)
    if any(isinstance(end, SimulationError) for end in in_process(path, law, n)):
        batched, alone = _both(law, items)
    else:
        with LawProcess(law, limits=FAST) as process:
            batched = g.run_variants(process, items, lanes=1)
        alone = _in_process_records(law, path, n)
    assert_same_records(batched, alone)
    correct = law.endswith((":Constrained", ":Cubic", "correct.py:Law"))
    passes = correct and scenario != "short/ex3.yaml"
    score = sum(v.passed for v in batched) / len(batched)
    assert (score == 1.0) == passes, [(v.failed_checks, v.reason) for v in batched]


# Exercise 3 over the exam's whole run; the 3R arm at T = 0.3 s (its rest after T too).
@pytest.mark.parametrize("law, scenario", [
    (f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law", "ex3.yaml"),
    (f"{LAWS / 'ex2.py'}:PrintedU", "short/ex2_planar3r.yaml"),
])
def test_batched_trajectories_are_the_in_process_runners(law, scenario, scenario_file):
    items = _items(scenario_file(scenario), 2, seed=5)
    with LawProcess(law, limits=FAST) as process:
        ends = bj.run_batched(process, items)
    for (_, s, _), end in zip(items, ends, strict=True):
        assert isinstance(end, runner.Result)
        here = runner.run(s, law=law, diagnosis=False).trajectory
        there = end.trajectory
        for name in ("t", "q", "qdot", "ctrl", "qacc", "command"):
            a, b = getattr(there, name), getattr(here, name)
            assert a.shape == b.shape, name
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=name)
        assert list(there.signals) == list(here.signals)
        for name, values in here.signals.items():
            np.testing.assert_allclose(there.signals[name], values, rtol=0, atol=1e-12,
                                       err_msg=name)


FAILS_ON_ONE = """
    import numpy as np

    class Law:  # a zero torque; on the variants of T > LONGER s it fails at its call CALL
        def __init__(self, model, setup):
            self.T = setup["controller"]["T"]
            self.n = model.nu
            self.calls = 0
            INIT
        def reset(self, model, data):
            RESET
        def __call__(self, model, data):
            self.calls += 1
            if self.T > LONGER and self.calls == CALL:
                FAILURE
            return [0.0] * self.n

    class Liar:
        def __len__(self): return 2
        def __getitem__(self, k): raise IndexError("no")
        def __array__(self, *a, **k): raise ValueError("no")
        def __float__(self): raise OverflowError("lies")
"""


def _law(tmp_path: Path, failure: str, *, call: int = 5, init: str = "pass",
         reset: str = "pass", longer: float = 2.0) -> str:
    """FAILS_ON_ONE failing on the variants of T > ``longer`` [s]."""
    body = (FAILS_ON_ONE.replace("FAILURE", failure).replace("CALL", str(call))
            .replace("INIT", init).replace("RESET", reset).replace("LONGER", repr(longer)))
    path = tmp_path / "one.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:Law"


# lanes: one batch (a busy folder's path), or two batches on two lanes (a grade alone):
# with two, the variants that fail (T > 2 s) fall in both batches.
@pytest.mark.parametrize("failure, call, reason, lanes", [
    ("raise RuntimeError('only here')", 5, "RuntimeError: only here", 2),
    ("return [0.0] * (self.n + 1)", 5, "expected 2 numbers, got 3", 1),
    ("return [0.0]", 150, "expected 2 numbers, got 1", 2),
    ("return [float('nan')] * self.n", 5, "non-finite", 1),
    ("return [0.0, float('inf')]", 250, "non-finite", 2),
    ("return Liar()", 5, "expected a sequence of numbers", 1),
    ("return [1e30] * self.n", 5, "the simulation failed", 2),  # it diverges
    ("import os; os._exit(3)", 5, "the law process exited with status 3", 1),
    ("import os; os._exit(3)", 5, "the law process exited with status 3", 2),
])
def test_a_failing_variant_fails_alone_with_the_per_variant_paths_reason(tmp_path, failure,
                                                                         call, reason, lanes):
    # Exercise 3 at T = 0.2 s: the variants of T > 0.2 s fail (call 250 is a quarter of
    # their shortest run), the others run to their end.
    items = _items(short_ex3(tmp_path), 5)
    batched, alone = _both(_law(tmp_path, failure, call=call, longer=0.2), items, lanes=lanes)
    assert_same_records(batched, alone)
    T = [v.data["controller"]["T"] for v in batched]
    assert any(t > 0.2 for t in T) and any(t <= 0.2 for t in T)
    dies = "os._exit" in failure
    for v, t in zip(batched, T, strict=True):
        if t > 0.2 or dies:  # it failed (a process that dies fails every variant it held)
            assert v.reason is not None and reason in v.reason, v.reason
        else:  # ran to its end: judged by its checks (a zero torque fails them)
            assert v.reason is None and v.checks, v.reason


@pytest.mark.parametrize("lanes", [1, 2])
def test_a_law_call_that_hangs_fails_every_variant_within_the_step_limit(tmp_path, lanes):
    law = _law(tmp_path, "import time; time.sleep(120)", call=5)
    items = _items("ex3.yaml", 5)
    limits = Limits(step=1.0, load=10.0)
    t0 = time.monotonic()
    with LawProcess(law, limits=limits) as process:
        batched = g.run_variants(process, items, lanes=lanes)
        assert not process.alive  # killed: its namespace went with it
    assert time.monotonic() - t0 < 60.0  # the judge did not wait for the law's 120 s
    for v in batched:  # the process held every variant: each fails with the reason
        assert v.reason is not None and "timed out after 1 s" in v.reason, v.reason
        assert "at step" in v.reason


@pytest.mark.parametrize("where, lanes", [("init", 1), ("reset", 1), ("reset", 2)])
def test_a_law_that_fails_when_built_or_reset_fails_alone(tmp_path, where, lanes):
    fail = "if self.T > 0.2: raise RuntimeError('not me')"
    law = _law(tmp_path, "pass", longer=0.2, **{where: fail})
    items = _items(short_ex3(tmp_path), 5)  # exercise 3 at T = 0.2 s
    batched, alone = _both(law, items, lanes=lanes)
    assert_same_records(batched, alone)
    failed = [v for v in batched if v.reason is not None]
    assert failed and len(failed) < len(batched)
    assert all("RuntimeError: not me" in v.reason and "at step 0" in v.reason for v in failed)


def test_more_variants_than_slots_run_in_groups(tmp_path, monkeypatch):
    law = f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law"
    items = _items(short_ex3(tmp_path), 4)  # exercise 3 at T = 0.2 s: the same records
    with LawProcess(law, limits=FAST) as process:
        together = g.run_variants(process, items, lanes=1)
    monkeypatch.setattr(w, "MAX_SLOTS", 2)
    with LawProcess(law, limits=FAST) as process:
        grouped = g.run_variants(process, items, lanes=1)
    assert [(v.checks, v.reason) for v in grouped] == [(v.checks, v.reason) for v in together]


def test_only_exercises_with_a_commanded_batched_form_are_batched():
    assert bj.batchable(_items("ex3.yaml", 1)) and bj.batchable(_items("ex2_rpr.yaml", 1))
    assert not bj.batchable(_items("ex1_i.yaml", 1))  # a velocity command: the loop's path
    # Joint ranges: exercise 3's batched normal force cannot tell their forces apart.
    ranged = load(SCENARIOS / "ex3.yaml").with_overrides({"params.joint_range": {"q2": [-3, 3]}})
    assert not commanded.takes_commands(ranged)
    assert not bj.batchable([])


def test_a_grade_alone_steps_two_batches_on_two_lanes_and_a_busy_folder_one(monkeypatch,
                                                                            scenario_file):
    """A grade alone overlaps two batches (one per lane); a folder with every core busy
    steps one batch, one round trip per step. The records are the same (exercise 3 at
    T = 0.2 s: a tenth of the steps, the same split)."""
    parts: list[list[int]] = []
    real = commanded.run_together

    def spy(ps, **kw):
        parts.append([len(exps) for exps, _ in ps])
        assert [source.lane for _, source in ps] == list(range(len(ps)))
        return real(ps, **kw)

    monkeypatch.setattr(commanded, "run_together", spy)
    law = f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law"
    items = _items(scenario_file("short/ex3.yaml"), 2)
    with LawProcess(law, limits=FAST) as process:
        two = g.run_variants(process, items, lanes=2)
    assert parts == [[2, 1]]
    with LawProcess(law, limits=FAST) as process:
        one = g.run_variants(process, items, lanes=1)
    assert parts == [[2, 1], [3]]
    assert_same_records(two, one)
    assert all(not v.passed for v in one)  # the wrong law fails on both paths


_ASKED_TWICE = """
class Law:
    def __init__(self, model, setup):
        self.command = [0.0] * model.nu
        self.last = None

    def reset(self, model, data):
        self.last = None

    def __call__(self, model, data):
        if data.time == self.last:
            print("asked twice at t =", data.time, flush=True)
        self.last = data.time
        return self.command
"""


@pytest.mark.parametrize("lanes", [1, 2])
def test_a_variant_that_ended_is_not_asked_again(tmp_path, lanes):
    """The variants end at steps of their own (their T differ): once one has ended, the
    law process is not asked for its slot again (its request is IDLE), so its law is
    never called twice at its last state."""
    law = tmp_path / "asked_twice.py"
    law.write_text(_ASKED_TWICE)
    items = _items(short_ex3(tmp_path), 5)
    # Variant 4 (T = 0.2036 s) ends before its neighbours 3 and 5, in either batching.
    T = [s.controller.T for _, s, _ in items]
    assert T[4] < min(T[3], T[5])
    with LawProcess(f"{law}:Law", limits=FAST) as process:
        runs = g.run_variants(process, items, lanes=lanes)
        process.close()
        said = process.output()
    assert len(runs) == len(items)
    assert "asked twice" not in said
