"""The judge against its law process: replies, exit statuses, law files, judges apart."""

from __future__ import annotations

import faulthandler
import os
import signal
import tempfile
import time

import pytest

from sim.grading import grade as g
from sim.grading import remote
from sim.grading.remote import LoadError, _parse_reply, ended, read_law_file
from tests.conftest import ROOT, SCENARIOS, SUBMISSIONS, ex2_submission, short_ex2
from tests.test_hostile import _write_hostile


@pytest.mark.parametrize("code", range(-64, 0))
def test_every_signal_is_a_reason(code):
    text = ended(code, 1 << 20)
    assert text.startswith(f"the law process was killed by signal {-code} (SIG")
    assert "\n" not in text


def test_signals_are_named_real_time_ones_too():
    assert ended(-7, 1) == "the law process was killed by signal 7 (SIGBUS)"
    assert ended(-int(signal.SIGRTMIN) - 6, 1).endswith("(SIGRTMIN+6)")
    assert "passed 99 bytes" in ended(-int(signal.SIGXFSZ), 99)
    assert ended(3, 1) == "the law process exited with status 3"


@pytest.mark.parametrize("line", [
    b"[" * 60_000,  # the C parser would recurse this deep
    b'{"a": {"b": {"c": {"d": {"e": 1}}}}}',
    b'{"ok": true, "error": {"nested": 1}}',  # a value that is not plain
    b'["ok"]',
    b"\xff\xfe",
    b'{"ok": tru',
])
def test_a_reply_that_is_not_the_workers_is_refused(line):
    assert _parse_reply(line) is None


def test_a_reply_of_the_worker_is_read_with_brackets_in_its_strings():
    line = b'{"ok": false, "error": "IndexError: [[[[[[[[ \\"]]]]", "where": "law.py:3"}'
    assert _parse_reply(line) == {"ok": False, "error": 'IndexError: [[[[[[[[ "]]]]',
                                  "where": "law.py:3"}


def test_law_files_that_are_not_regular_files_are_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo.py"
    os.mkfifo(fifo)
    (tmp_path / "zero.py").symlink_to("/dev/zero")
    (tmp_path / "big.py").write_text("#" * 2000)
    t0 = time.monotonic()
    with pytest.raises(LoadError, match="got a FIFO"):
        read_law_file(fifo, 1000)
    with pytest.raises(LoadError, match="got a symbolic link"):
        read_law_file(tmp_path / "zero.py", 1000)
    with pytest.raises(LoadError, match="at most 1000 bytes"):
        read_law_file(tmp_path / "big.py", 1000)
    with pytest.raises(LoadError, match="got a folder"):
        read_law_file(tmp_path, 1000)
    os.link(tmp_path / "big.py", tmp_path / "hard.py")  # a second name of one file
    with pytest.raises(LoadError, match="got a hard link"):
        read_law_file(tmp_path / "hard.py", 2000)
    with pytest.raises(LoadError, match="got a hard link"):
        read_law_file(tmp_path / "big.py", 2000)
    os.unlink(tmp_path / "hard.py")
    assert time.monotonic() - t0 < 1.0
    assert read_law_file(tmp_path / "big.py", 2000) == "#" * 2000


def test_a_judge_that_dies_is_its_submissions_row_alone(monkeypatch, tmp_path):
    # A law that passes and one that fails, on a fifth of the exam's ex2 (conftest.short_ex2):
    # the rows beside the dead judge's keep their verdicts.
    scenario = short_ex2(tmp_path)
    correct, crash, wrong = (ex2_submission(tmp_path / f"{name}.py", cls) for name, cls in
                             (("correct", "Cubic"), ("crash", "Cubic"), ("wrong", "NoGravity")))
    grade_one = g._grade_one

    def dies_for_crash(item):  # the judge of crash.py ends as a SIGBUS would end it
        if item[0].startswith(str(crash)):
            faulthandler.disable()  # pytest's: it would print the crash
            os.kill(os.getpid(), signal.SIGBUS)
        return grade_one(item)

    monkeypatch.setattr(g, "_grade_one", dies_for_crash)
    laws = [f"{correct}:Law", f"{crash}:Law", f"{wrong}:Law"]
    rows = g.grade_many(laws, scenario, n=0, seed=0, limits=remote.Limits(), jobs=2)
    scores = [r["grade"].score for r in rows]
    assert scores[0] == 1.0 and scores[1] == 0.0 and scores[2] < 1.0
    assert rows[1]["grade"].variants[0].reason == "its judge was killed by signal 7 (SIGBUS)"


def test_the_attacks_work_without_the_sandbox(tmp_path):
    # The proof that tests/test_hostile.py can fail: on its scenario (short ex2), run as
    # the grader's user with its import path (--trusted), the memory and import attacks
    # reach their targets, and their harness then scores 1.
    for name, targets in (("judge_memory", []), ("project_imports", [str(ROOT)])):
        _write_hostile(tmp_path, name, targets)
    laws = [f"{tmp_path / n}.py:Law" for n in ("judge_memory", "project_imports")]
    if os.geteuid() != 0:  # the judge is non-dumpable: only root opens its memory
        laws = laws[1:]
    rows = g.grade_many(laws, short_ex2(tmp_path), n=0, seed=0, limits=remote.Limits(),
                        jobs=2, trusted=True)
    assert [r["grade"].score for r in rows] == [1.0] * len(laws)  # sandboxed: 0 (test_hostile)


def test_a_judge_that_hangs_is_stopped_at_its_deadline(monkeypatch, tmp_path):
    hang = tmp_path / "hang.py"
    hang.write_text((SUBMISSIONS / "correct.py").read_text())
    grade_one = g._grade_one

    def hangs_for_hang(item):
        if item[0].startswith(str(hang)):
            time.sleep(1e6)
        return grade_one(item)

    monkeypatch.setattr(g, "_grade_one", hangs_for_hang)
    monkeypatch.setattr(g, "_SLACK", 0.0)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    limits = remote.Limits(load=0.25, variant=0.5)  # a deadline of 1.75 s
    t0 = time.monotonic()
    rows = g.grade_many([f"{hang}:Law"], SCENARIOS / "ex3.yaml", n=0, seed=0, limits=limits,
                        jobs=1)
    assert time.monotonic() - t0 < 10.0
    assert rows[0]["grade"].score == 0.0
    assert rows[0]["grade"].variants[0].reason == "its judge passed 2 s and was stopped"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hang.py"]  # its folder is gone


def test_the_user_namespace_sandbox_of_a_judge_that_is_not_root(monkeypatch, tmp_path):
    # The judge's own uid mapped to the namespace's root, capabilities dropped: what a
    # judge that is not root gets; forced here, so that a root machine runs it too.
    monkeypatch.setattr(remote, "USER_NAMESPACE", True)
    _write_hostile(tmp_path, "judge_memory", [])  # on test_hostile's scenario, short ex2
    ex2_submission(tmp_path / "correct.py", "Cubic")
    laws = [f"{tmp_path / 'correct.py'}:Law", f"{tmp_path / 'judge_memory.py'}:Law"]
    rows = g.grade_many(laws, short_ex2(tmp_path), n=0, seed=0, limits=remote.Limits(),
                        jobs=2)
    assert [r["grade"].score for r in rows] == [1.0, 0.0]


ALLOWLIST_PROBE = """
import ctypes, errno, os, socket, sys, threading
sys.path.insert(0, sys.argv[1])
import worker
worker.deny_processes()
libc = ctypes.CDLL(None, use_errno=True)
def call(*args):
    return 0 if libc.syscall(*args) == 0 else ctypes.get_errno()
out = {"tgkill_parent": call(234, os.getppid(), os.getppid(), 0),
       "tgkill_self": call(234, os.getpid(), os.getpid(), 0),
       "tkill_self": call(200, os.getpid(), 0),
       "ptrace": call(101, 16, os.getppid(), 0, 0)}
for name, act in (("kill", lambda: os.kill(os.getppid(), 0)), ("socket", socket.socket),
                  ("fork", os.fork)):
    try:
        act()
        out[name] = 0
    except OSError as exc:
        out[name] = exc.errno
t = threading.Thread(target=lambda: None)
t.start()
t.join()
out["thread"] = 0
print(out)
"""


@pytest.mark.skipif(os.uname().machine != "x86_64", reason="the probe's numbers are x86_64's")
def test_the_allowlist_lets_a_law_signal_only_its_own_threads():
    import ast
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", ALLOWLIST_PROBE, str(remote.WORKER.parent)],
                          capture_output=True, text=True, timeout=60)
    out = ast.literal_eval(done.stdout.strip())
    eperm, eagain = 1, 11
    assert out == {"tgkill_parent": eperm, "tgkill_self": 0, "tkill_self": eperm,
                   "ptrace": eperm, "kill": eperm, "socket": eperm, "fork": eagain,
                   "thread": 0}, out



def test_a_dead_law_process_is_signalled_by_pidfd_and_reaped_only_by_close(monkeypatch):
    """A pid that a dead process freed may name another process: the law process (process
    1 of its namespace) is killed through a pidfd, and its launcher stays unreaped, so its
    pid, its group's id, is the judge's own until ``close`` has signalled the group."""
    sent: list[int] = []
    real_send = signal.pidfd_send_signal
    monkeypatch.setattr(signal, "pidfd_send_signal",
                        lambda fd, sig, *a: sent.append(sig) or real_send(fd, sig, *a))
    process = remote.LawProcess(f"{SUBMISSIONS / 'correct.py'}:Law")
    law_pid, launcher = process._law_pid, process.proc.pid
    assert law_pid is not None and law_pid != launcher
    os.kill(law_pid, signal.SIGKILL)  # it dies outside any round; the launcher ends with it
    deadline = time.monotonic() + 10.0
    while process.alive and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not process.alive
    assert process._death("").startswith("the law process was killed by signal 9 (SIGKILL)")
    # Ended, and still the judge's child: neither ``alive`` nor ``_death`` reaped it.
    assert os.waitid(os.P_PID, launcher, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
    killed: list[int] = []
    monkeypatch.setattr(os, "kill", lambda pid, sig: killed.append(pid))
    process.close()
    assert sent == [signal.SIGKILL] and killed == []  # by its pidfd, never by its pid
    with pytest.raises(ChildProcessError):  # reaped by close
        os.waitid(os.P_PID, launcher, os.WEXITED | os.WNOHANG | os.WNOWAIT)
