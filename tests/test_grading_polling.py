"""The bells polled before a wait sleeps (worker.await_ring, LawProcess._pace).

A grade alone has a core for the judge and one for the law process; each side then
polls its bell for a while before it sleeps on it, so that the answer is caught awake.
Only while the machine's running tasks fit on its cores (a poller takes the core of any
other task), never on one core, never in a folder whose jobs take every core; the
records are the same either way.
"""

from __future__ import annotations

import select
import socket
import tempfile
import time

import pytest

from sim.grading import grade as g
from sim.grading import remote
from sim.grading import worker as w
from sim.grading.remote import LawProcess, Limits, cores_to_spare, process_state
from tests.conftest import SUBMISSIONS, short_ex3
from tests.test_grading_batched import LAWS, _in_process_records, _items, assert_same_records

FAST = Limits(step=2.0, load=10.0)
ZERO = f"{LAWS / 'ex3.py'}:Zero"  # exercise 3's law of no torque: a round trip and no work


@pytest.fixture(autouse=True)
def _private_tmp(tmp_path_factory, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path_factory.mktemp("grade_tmp")))


def test_cores_are_to_spare_while_no_other_task_runs_beside_the_two():
    # The judge reads it, so it counts itself; the law process may be counted too.
    assert cores_to_spare(b"0.52 0.31 0.20 2/131 4242\n", 2, True)  # the two alone
    assert cores_to_spare(b"0.52 0.31 0.20 1/131 4242\n", 2, False)
    assert not cores_to_spare(b"0.52 0.31 0.20 2/131 4242\n", 2, False)  # another task
    assert not cores_to_spare(b"2.10 1.90 1.70 3/131 4242\n", 2, True)
    assert cores_to_spare(b"2.10 1.90 1.70 3/131 4242\n", 4, True)
    assert cores_to_spare(b"2.10 1.90 1.70 4/131 4242\n", 4, True)  # two others, the two
    assert not cores_to_spare(b"2.10 1.90 1.70 4/131 4242\n", 4, False)  # three others
    assert not cores_to_spare(b"0.00 0.00 0.00 1/90 17\n", 1, False)  # the law needs it
    for text in (b"", b"0.1 0.2 0.3", b"0.1 0.2 0.3 x/90 17"):  # not /proc/loadavg's
        assert not cores_to_spare(text, 8, False)


def test_a_process_state_is_read_after_its_commands_last_parenthesis():
    assert process_state(b"4242 (python3) R 1 4242 4242 0 -1") == b"R"
    assert process_state(b"4242 (a) R (b) S 1 4242 4242 0 -1") == b"S"  # a law's own name
    assert process_state(b"") == b""


def test_the_judge_reads_its_law_process_as_running_or_not():
    with LawProcess(ZERO, limits=FAST) as process:
        pid = process._law_pid
        assert pid is not None
        with open(f"/proc/{pid}/stat", "rb") as f:
            assert process_state(f.read()) in (b"S", b"R")  # asleep on its bell, or polling


def test_a_ring_is_awaited_for_the_spin_at_most_and_left_to_read():
    a, b = socket.socketpair()
    try:
        poller = select.poll()
        poller.register(b.fileno(), select.POLLIN)
        t0 = time.perf_counter()
        w.await_ring(poller, 0.02)  # no ring: back when the spin is over
        assert time.perf_counter() - t0 >= 0.02
        a.send(b"!")
        t0 = time.perf_counter()
        w.await_ring(poller, 60.0)  # a ring in: back at once, long before the spin
        assert time.perf_counter() - t0 < 30.0
        b.setblocking(False)
        assert b.recv(8) == b"!"  # the ring is still there for the read that follows
    finally:
        a.close()
        b.close()


def test_both_sides_poll_only_while_cores_are_to_spare(monkeypatch):
    spare = [True]
    monkeypatch.setattr(remote, "_cores_to_spare", lambda peer: spare[0])
    with LawProcess(ZERO, limits=FAST, spin_us=150) as process:
        assert process.header[w.SPIN] == 150 and process._spin == pytest.approx(150e-6)
        spare[0] = False
        process._pace()
        assert process.header[w.SPIN] == 0 and process._spin == 0.0
        spare[0] = True
        process._pace()
        assert process.header[w.SPIN] == 150
    with LawProcess(ZERO, limits=FAST, spin_us=0) as process:  # never asked to
        assert process.header[w.SPIN] == 0 and process._spin == 0.0
    with LawProcess(ZERO, limits=FAST, spin_us=10**6) as process:  # capped
        assert process._spin == pytest.approx(w.MAX_SPIN_US * 1e-6)


def test_the_rounds_look_at_the_load_as_they_go(tmp_path, monkeypatch):
    """A run longer than _PACE_EVERY rounds stops polling when the machine gets busy."""
    looks = []

    def busy(peer: int | None) -> bool:
        looks.append(1)
        return len(looks) == 1  # spare at the start, busy afterwards

    monkeypatch.setattr(remote, "_cores_to_spare", busy)
    law = f"{SUBMISSIONS / 'correct.py'}:Law"
    items = _items(short_ex3(tmp_path), 1)
    with LawProcess(law, limits=FAST) as process:
        assert process.header[w.SPIN] == remote.SPIN_US
        g.run_variants(process, items, lanes=2)
        assert len(looks) > 1 and process.header[w.SPIN] == 0


@pytest.mark.parametrize("lanes", [1, 2])
def test_polling_gives_the_in_process_records(tmp_path, monkeypatch, lanes):
    """Both sides polling (the machine taken as idle) change no record of a grade."""
    monkeypatch.setattr(remote, "_cores_to_spare", lambda peer: True)
    polled = []
    real = w.await_ring

    def spy(poller, spin):
        polled.append(spin)
        real(poller, spin)

    monkeypatch.setattr(w, "await_ring", spy)
    law = f"{SUBMISSIONS / 'forgot_velocity_term.py'}:Law"
    scenario = short_ex3(tmp_path)
    n = 2
    with LawProcess(law, limits=FAST) as process:
        records = g.run_variants(process, _items(scenario, n), lanes=lanes)
    assert polled and all(s == pytest.approx(remote.SPIN_US * 1e-6) for s in polled)
    assert_same_records(records, _in_process_records(law, scenario, n))


def test_a_folder_whose_jobs_take_every_core_never_polls(tmp_path, monkeypatch):
    spins = []

    class Spy(LawProcess):
        def __init__(self, *args, **kw):
            spins.append(kw.get("spin_us"))
            super().__init__(*args, **kw)

    monkeypatch.setattr(g, "LawProcess", Spy)
    scenario = short_ex3(tmp_path)
    g.grade(ZERO, scenario, n=0, limits=FAST, lanes=1)
    g.grade(ZERO, scenario, n=0, limits=FAST)  # alone: two lanes, polling
    assert spins == [0, remote.SPIN_US]
