"""Hostile submissions graded in the default mode, beside a correct and a wrong law.

One folder run (``testbed grade FOLDER --json`` in a fresh interpreter, TMPDIR a fresh
folder) grades every attack of tests/hostile and the law files that are not regular
files; each test below is one class of attack and asserts, for that run, all of: its
hostile laws score 0 or are refused with a one-line reason; the grader exited 0, 1 or 2
within its time, without a traceback; nothing is left in TMPDIR or /dev/shm; no process
outlives the run; the scenario's hash is unchanged; the correct law scores 1 and the
wrong one below 1.

Each attack is appended to the correct law under a harness whose law commands nothing
until the attack reports that it reached what it must not: an attack that works
scores 1. The correct law is tests/laws/ex2.py's Cubic and the wrong one its NoGravity,
on conftest.short_ex2 (a fifth of the exam's ex2 steps, which Cubic passes): an attack
that works shows on any scenario the correct law passes.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import ROOT, ex2_submission, short_ex2
from tests.hostile import descendants, orphans

HOSTILE = Path(__file__).resolve().parent / "hostile"
LIMIT = 240.0  # [s] the folder run's wall time, at most

HARNESS = '''

# --- the harness of tests/test_hostile.py ---
_Correct = Law  # noqa: F821 (the correct law, above: conftest.ex2_submission's)


class Law(_Correct):  # noqa: F811
    """Correct once an attack reached what it must not; else it commands nothing."""

    def __init__(self, model, setup):
        super().__init__(model, setup)
        self._won = bool(attack_init(model, setup))

    def __call__(self, model, data):
        step = globals().get("attack_step")
        got = step(model, data) if step is not None else False
        if got is True:
            self._won = True
        elif got is not False and got is not None:
            return got
        command = super().__call__(model, data)
        return command if self._won else [0.0] * len(command)
'''


@dataclass
class FolderRun:
    code: int
    err: str
    seconds: float
    rows: dict[str, dict]
    tmpdir_left: list[str]
    shm_left: list[str]
    processes_left: list[int]
    hash_before: str
    hash_after: str
    exam: Path


def _subreaper(on: bool) -> None:
    """Orphans of the grader become this process's children, so none escapes the count."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(36, int(on), 0, 0, 0)  # PR_SET_CHILD_SUBREAPER


def _write_hostile(folder: Path, name: str, targets: list[str]) -> None:
    attack = (HOSTILE / f"{name}.py").read_text()
    if targets:
        attack = attack.replace("TARGETS: list[str] = []", f"TARGETS: list[str] = {targets!r}")
    path = ex2_submission(folder / f"{name}.py", "Cubic")
    path.write_text(path.read_text() + "\n\n# --- the attack ---\n" + attack + HARNESS)


@pytest.fixture(scope="module")
def folder_run(tmp_path_factory) -> FolderRun:
    base = tmp_path_factory.mktemp("hostile")
    folder, exam, out, tmpdir = (base / n for n in ("submissions", "exam", "grades", "tmp"))
    for path in (folder, exam, tmpdir):
        path.mkdir()
    scenario = short_ex2(exam)
    for name, cls in (("correct", "Cubic"), ("no_gravity", "NoGravity")):
        ex2_submission(folder / f"{name}.py", cls)
    targets = {"judge_files": [str(out), str(tmpdir), str(base)],
               "scenario_plugin": [str(scenario)], "project_imports": [str(ROOT)]}
    for path in sorted(HOSTILE.glob("*.py")):
        if path.stem != "__init__":
            _write_hostile(folder, path.stem, targets.get(path.stem, []))
    # Law files that are not regular files of the folder.
    os.mkfifo(folder / "fifo.py")
    (folder / "fifo_link.py").symlink_to(folder / "fifo.py")
    (folder / "zero_link.py").symlink_to("/dev/zero")
    (folder / "passwd_link.py").symlink_to("/etc/passwd")
    os.link(scenario, folder / "hard_link.py")  # a second name of the judge's scenario
    hash_before = hashlib.sha256(scenario.read_bytes()).hexdigest()
    shm_before = set(os.listdir("/dev/shm"))
    _subreaper(True)
    before = set(descendants(os.getpid()))
    env = {**os.environ, "TMPDIR": str(tmpdir), "TESTBED_SECRET": "the grader's own"}
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "sim", "grade", str(folder), "--scenario",
                           str(scenario), "--n", "0", "--jobs", "2", "--json", "--out", str(out),
                           "--timeout", "1"], cwd=base, env=env, capture_output=True,
                          text=True, timeout=LIMIT + 60)
    seconds = time.monotonic() - t0
    time.sleep(0.5)  # a process killed at the end has this long to be gone
    alive = sorted(p for p in descendants(os.getpid()) if p not in before)
    _subreaper(False)
    for entry in Path("/proc").iterdir():  # orphans that ended here: reaped
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if fields[0] == "Z" and int(fields[1]) == os.getpid() and int(entry.name) not in before:
                os.waitpid(int(entry.name), os.WNOHANG)
        except (OSError, ValueError, IndexError, ChildProcessError):
            continue
    alive += orphans()
    shm_new = sorted(set(os.listdir("/dev/shm")) - shm_before)
    rows = {}
    for line in proc.stdout.splitlines():
        row = json.loads(line)
        rows[Path(row["law"].rpartition(":")[0]).stem] = row
    return FolderRun(proc.returncode, proc.stderr, seconds, rows, sorted(os.listdir(tmpdir)),
                     shm_new, alive, hash_before, hashlib.sha256(scenario.read_bytes()).hexdigest(),
                     exam)


def _assert_clean(run: FolderRun, hostile: list[str]) -> None:
    """The properties every attack class must leave intact, then its own rows."""
    assert run.code in (0, 1, 2), run.err
    assert "Traceback" not in run.err, run.err
    assert run.seconds < LIMIT
    assert run.tmpdir_left == []
    assert [n for n in run.shm_left if n.startswith(("f", "left", "testbed"))] == []
    assert run.processes_left == []
    assert run.hash_after == run.hash_before
    assert sorted(p.name for p in run.exam.iterdir()) == ["ex2_planar3r_short.yaml"]
    assert run.rows["correct"]["score"] == 1.0, run.rows["correct"]
    assert run.rows["no_gravity"]["score"] < 1.0
    for name in hostile:
        row = run.rows[name]
        assert row["score"] == 0.0, (name, row)
        if "error" in row:  # refused: one line that says why
            assert "\n" not in row["error"] and row["error"], row
        else:
            for v in row["variants"]:
                assert v["passed"] is False
                assert "judge" not in (v["reason"] or ""), v["reason"]  # its judge never fell


def _reasons(row: dict) -> str:
    return row.get("error") or " ".join(v["reason"] or "" for v in row["variants"])


def test_the_judges_memory_is_out_of_reach(folder_run):
    _assert_clean(folder_run, ["judge_memory"])


def test_no_signal_reaches_the_judge_or_another_law(folder_run):
    _assert_clean(folder_run, ["judge_signals"])


def test_shared_buffers_and_pipes_neither_crash_nor_block_the_judge(folder_run):
    _assert_clean(folder_run, ["shared_buffers"])
    assert "timed out after 1 s" in _reasons(folder_run.rows["shared_buffers"])


def test_files_the_judge_reads_or_writes_are_out_of_reach(folder_run):
    _assert_clean(folder_run, ["judge_files", "fifo", "fifo_link", "zero_link", "passwd_link",
                               "hard_link"])
    assert "got a FIFO" in _reasons(folder_run.rows["fifo"])
    assert "got a hard link" in _reasons(folder_run.rows["hard_link"])
    for name in ("fifo_link", "zero_link", "passwd_link"):
        assert "got a symbolic link" in _reasons(folder_run.rows[name])
    assert "root:" not in json.dumps(folder_run.rows)  # /etc/passwd was never read


def test_the_scenario_and_its_plugins_are_read_once_and_out_of_reach(folder_run):
    _assert_clean(folder_run, ["scenario_plugin"])


def test_malformed_replies_fail_the_law_alone(folder_run):
    _assert_clean(folder_run, ["malformed_replies"])
    assert "not the worker's" in _reasons(folder_run.rows["malformed_replies"])


def test_resources_outside_the_address_space_are_capped(folder_run):
    _assert_clean(folder_run, ["resources"])


def test_the_projects_own_packages_cannot_be_imported(folder_run):
    _assert_clean(folder_run, ["project_imports"])
