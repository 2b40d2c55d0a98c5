"""A submission's variants in lockstep: one law process, one round trip per control step.

The verdict of every variant is the in-process runner's (the same checks, passed or not,
with the same error over tolerance); a variant whose law fails stops alone, and a law
process that dies fails every variant it held, each with the reason.
"""

from __future__ import annotations

import os
import socket
import tempfile
import textwrap
from pathlib import Path
from types import SimpleNamespace

import mujoco
import pytest
import yaml

from sim import runner
from sim.grading import grade as g
from sim.grading import variants
from sim.grading import worker as w
from sim.grading.remote import Lane, LawProcess, Limits
from sim.scenario import load
from tests.conftest import LAWS, SCENARIOS, SUBMISSIONS, in_process, short_ex3
from tests.hostile import leftovers

FAST = Limits(step=2.0, load=10.0)  # a law call may wait its turn on a loaded machine


@pytest.fixture(autouse=True)
def _private_tmp(tmp_path_factory, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path_factory.mktemp("grade_tmp")))


def _law(tmp_path: Path, name: str, body: str) -> str:
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:Law"


def _in_process(scenario: Path, law: str, n: int) -> list[runner.Result]:
    """The runner's results of the ``n`` + 1 variants (seed 0), in this process.

    Computed once per scenario, law and n in a worker (conftest.in_process): the verdicts
    of one lane and of two, and the batched judge's records, are compared with the same
    reference runs (read only).
    """
    return list(in_process(scenario, law, n))


def assert_same_verdicts(grade: g.Grade, here: list[runner.Result]) -> None:
    """Each variant of the grade has the in-process run's checks, to 1e-12."""
    assert len(grade.variants) == len(here)
    for v, r in zip(grade.variants, here, strict=True):
        assert v.reason is None and r.failure is None, v.reason
        assert list(v.checks) == [c.name for c in r.checks]
        for c in r.checks:
            passed, badness = v.checks[c.name]
            assert passed == bool(c.passed), (v.index, c.name)
            assert badness == pytest.approx(g._badness(c), rel=1e-12, abs=1e-15), (v.index, c.name)
        assert v.passed == r.passed


# n = 2: the variants of the lanes' test and of the batched judge's records (the same
# reference runs, made once in a worker).
@pytest.mark.parametrize("name", ["correct.py", "forgot_velocity_term.py"])
def test_a_lockstep_grade_has_the_in_process_verdicts(name):
    law = f"{SUBMISSIONS / name}:Law"
    grade = g.grade(law, SCENARIOS / "ex3.yaml", n=2, seed=0)
    assert_same_verdicts(grade, _in_process(SCENARIOS / "ex3.yaml", law, 2))
    assert (grade.score == 1.0) == (name == "correct.py")


def test_variants_of_another_length_and_period_step_together(write_scenario):
    # Exercise 1 (a velocity command, its own control period): durations drawn apart.
    text = (SCENARIOS / "ex1_i.yaml").read_text()
    law = "controllers.min_energy_velocity:MinEnergyVelocity"
    path = write_scenario(text, "ex1_i.yaml")
    grade = g.grade(law, path, n=2, seed=3)
    assert_same_verdicts(grade, [runner.run(x, law=law, diagnosis=False) for x in variants.draw(
        yaml.safe_load(text), load(path), n=2, seed=3).scenarios])


FAILS_ON_ONE = """
    import numpy as np

    class Law:  # a zero torque; on the variants of T > LONGER s it fails at its 5th call
        def __init__(self, model, setup):
            import importlib.util, sys
            self.T = setup["controller"]["T"]
            self.n = model.nu
            self.calls = 0
        def reset(self, model, data):
            pass
        def __call__(self, model, data):
            self.calls += 1
            if self.T > LONGER and self.calls == 5:
                FAILURE
            return [0.0] * self.n
"""


@pytest.mark.parametrize("failure, reason", [
    ("raise RuntimeError('only here')", "RuntimeError: only here"),
    ("return [0.0] * (self.n + 1)", "expected 2 numbers, got 3"),
    ("return [float('nan')] * self.n", "non-finite"),
    ("return Liar()", "expected a sequence of numbers"),
])
def test_a_variant_whose_law_fails_stops_alone(tmp_path, failure, reason):
    body = FAILS_ON_ONE.replace("FAILURE", failure).replace("LONGER", "0.2") + """
    class Liar:
        def __len__(self): return 2
        def __getitem__(self, k): raise IndexError("no")
        def __array__(self, *a, **k): raise ValueError("no")
        def __float__(self): raise OverflowError("lies")
    """
    # Exercise 3 at T = 0.2 s: the variants of T > 0.2 s fail, the others run to their end.
    grade = g.grade(_law(tmp_path, "one", body), short_ex3(tmp_path), n=6, seed=0,
                    limits=FAST)
    T = [v.data["controller"]["T"] for v in grade.variants]
    assert any(t > 0.2 for t in T) and any(t <= 0.2 for t in T)
    for v, t in zip(grade.variants, T, strict=True):
        if t > 0.2:  # failed at its 5th call, with its reason
            assert v.reason is not None and reason in v.reason and "at step 4" in v.reason, v.reason
        else:  # ran to its end: judged by its checks (a zero torque fails them)
            assert v.reason is None and v.checks, v.reason
    assert leftovers(os.getpid()) == []


def test_a_law_process_that_dies_fails_every_variant_it_held(tmp_path):
    body = FAILS_ON_ONE.replace("FAILURE", "import os; os._exit(3)").replace("LONGER", "2.0")
    grade = g.grade(_law(tmp_path, "dies", body), SCENARIOS / "ex3.yaml", n=6, seed=0,
                    limits=FAST)
    assert grade.score == 0.0
    for v in grade.variants:
        assert v.reason is not None and "the law process exited with status 3" in v.reason


def test_a_slow_law_call_is_timed_per_call_not_per_round(tmp_path):
    # Each call takes 0.1 s: a round of 7 variants takes 0.7 s, past the step limit of
    # 0.3 s, yet no call is: the run goes on (two steps, then the wall time stops it).
    body = """
        import time
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                time.sleep(0.1)
                return [0.0] * self.n
    """
    grade = g.grade(_law(tmp_path, "slow", body), SCENARIOS / "ex3.yaml", n=6, seed=0,
                    limits=Limits(step=0.3, variant=0.3))
    for v in grade.variants:
        assert "passed its wall time of 2.1 s for the run" in v.reason, v.reason


def test_more_variants_than_slots_run_in_groups(tmp_path, monkeypatch):
    law = f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law"
    # The five variants in one group (MAX_SLOTS is 64), graded before the limit is narrowed:
    # graded after, they would run in the same groups of two as the runs they are compared
    # with. Exercise 3 at T = 0.2 s: the same records two ways need no longer runs.
    scenario = short_ex3(tmp_path)
    together = g.grade(law, scenario, n=4, seed=0)
    monkeypatch.setattr(w, "MAX_SLOTS", 2)
    s = load(scenario)
    drawn = variants.draw(yaml.safe_load(scenario.read_text()), s, n=4, seed=0)
    with LawProcess(law) as process:
        groups = g.run_lockstep(process, list(zip(range(5), drawn.scenarios, drawn.data,
                                                  strict=True)))
    # ``together`` ran on the batched judge: the same verdicts, the badness to 1e-12.
    assert [v.failed_checks for v in groups] == [v.failed_checks for v in together.variants]
    for grouped, one in zip(groups, together.variants, strict=True):
        assert list(grouped.checks) == list(one.checks)
        for name, (ok, badness) in one.checks.items():
            assert grouped.checks[name] == (ok, pytest.approx(badness, rel=1e-12)), name


# The submissions on the exam's exercise 3 (the correct one passes every check of a whole
# run); the wrong laws on the short forms (conftest.scenario_file), where they fail.
@pytest.mark.parametrize("law, scenario", [
    (f"{SUBMISSIONS / 'correct.py'}:Law", "ex3.yaml"),
    (f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law", "ex3.yaml"),
    (f"{LAWS / 'ex3.py'}:PrintedF", "short/ex3.yaml"),
    (f"{LAWS / 'ex2.py'}:PrintedU", "short/ex2_planar3r.yaml"),
])
@pytest.mark.parametrize("lanes", [1, 2])
def test_one_lane_or_two_the_verdicts_are_the_in_process_ones(law, scenario, lanes,
                                                               scenario_file):
    # Two lanes: the judge steps half of the variants while the law process answers the
    # other half; one: every round trip waits. Either way each variant is the runner's.
    path = scenario_file(scenario)
    drawn = variants.draw(yaml.safe_load(path.read_text()), load(path), n=2, seed=0)
    with LawProcess(law, limits=FAST) as process:
        runs = g.run_lockstep(process, list(zip(range(3), drawn.scenarios, drawn.data,
                                                strict=True)), lanes=lanes)
    grade = g.Grade(law=law, scenario=scenario, n=2, seed=0, variants=runs)
    assert_same_verdicts(grade, _in_process(path, law, 2))
    assert (grade.score == 1.0) == law.endswith("correct.py:Law")


def test_lanes_are_answered_in_the_order_they_were_posted(tmp_path):
    # Lane 1 posted before lane 0: the worker answers the older request first, and a
    # collect finds its answer even when an earlier wait read its ring.
    s = load(SCENARIOS / "ex3.yaml")
    law = _law(tmp_path, "slot", """
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data): return [data.time, float(self.n)]
    """)
    prepared = runner.prepare(s)
    m = prepared.robot.model
    datas = [mujoco.MjData(m) for _ in range(4)]
    for k, d in enumerate(datas):
        d.time = 0.25 * k
    with LawProcess(law, limits=FAST) as process:
        laws = [process.build(k, m, {}, clear=k == 0) for k in range(4)]
        process.begin(4)
        lanes = [Lane(process, 0, laws[:2], datas[:2]), Lane(process, 1, laws[2:], datas[2:])]
        for _ in range(2):  # the resets, then a step
            process.post(lanes[1])
            process.post(lanes[0])
            process.collect(lanes[0])  # reads lane 1's ring first: waits on for its own
            process.collect(lanes[1])
            for law_, d in zip(laws, datas, strict=True):
                answer = law_._answered(d)
        assert [law_._answer for law_ in laws] == [None] * 4
        del answer
        for k, d in enumerate(datas):
            d.time = 1.0 + k
        for lane in lanes:
            process.post(lane)
        for lane in lanes:
            process.collect(lane)
        assert [law_._answered(d) for law_, d in zip(laws, datas, strict=True)] == [
            [1.0 + k, 2.0] for k in range(4)]


def test_the_worker_answers_the_oldest_request_first():
    # Two lanes waiting (lane 1 posted first, then lane 0), then a ring without a
    # request (a control message): the worker answers lane 1, then lane 0, then returns.
    # Its reasons go out in that order, which is the order the judge collects them in.
    judge_end, worker_end = socket.socketpair()
    reply_judge, reply_worker = socket.socketpair()
    ints = memoryview(bytearray(w.FLOATS_AT)).cast("q")
    for lane, (seq, lo) in enumerate(((6, 0), (5, 1))):
        at = w.lane_ints(lane)
        ints[at + w.REQ], ints[at + w.LO], ints[at + w.HI] = seq, lo, lo + 1
    for k in (0, 1):
        ints[w.slot_ints(k) + w.WANT] = w.STEP
    judge_end.sendall(b"!!!")
    worker = w.Worker(SimpleNamespace(ctl_in=-1, ctl_out=-1, bell_in=worker_end.fileno(),
                                      bell_out=reply_worker.fileno(), shm=-1))
    answered = []

    def answer(slot, kind, label, k, forward):
        answered.append((k, ints[w.lane_ints(1 - k) + w.REP]))
        return w.OK, 0

    worker.answer = answer
    slots = [w.Slot(None, None, None, None, None, w.slot_ints(k)) for k in (0, 1)]
    worker.serve(ints, [4, 4], [*slots, *[None] * (w.MAX_SLOTS - 2)], "law.py", None)
    assert answered == [(1, 0), (0, 5)]  # slot 1 first; slot 0 after lane 1's reply
    assert [ints[w.lane_ints(lane) + w.REP] for lane in (0, 1)] == [6, 5]
    assert reply_judge.recv(16) in (b"!!", b"!")
    for s in (judge_end, worker_end, reply_judge, reply_worker):
        s.close()
