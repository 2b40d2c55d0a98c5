"""Hostile submissions (each file an attack, run by tests/test_hostile.py), and helpers.

Each ``*.py`` here defines ``attack_init(model, setup)`` and may define
``attack_step(model, data)``: each returns True when the attack reached something it
must not (a process of the judge, a file outside the sandbox, the grader's packages...).
The test appends the file to a correct law (tests/laws/ex2.py's Cubic, graded on
conftest.short_ex2) under a harness whose law is correct only once an attack returned
True: an attack that works scores 1.
"""

from __future__ import annotations

from pathlib import Path

SANDBOX_UIDS = range(0x40000, 0x40000 + (1 << 23))  # sim.grading.remote._UID_BASE + a pid


def _processes() -> dict[int, tuple[int, int]]:
    """pid -> (parent pid, real uid) of every live process (zombies left out)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                if fields[0] == "Z":
                    continue
                ppid = int(fields[1])
                uid = int(next(line for line in (entry / "status").read_text().splitlines()
                               if line.startswith("Uid:")).split()[1])
            except (OSError, ValueError, IndexError, StopIteration):
                continue
            out[int(entry.name)] = (ppid, uid)
    return out


def descendants(root: int) -> list[int]:
    """Live descendants of ``root`` (zombies left out)."""
    procs = _processes()
    found, todo = [], [root]
    while todo:
        parent = todo.pop()
        kids = [p for p, (pp, _) in procs.items() if pp == parent]
        found += kids
        todo += kids
    return found


def orphans() -> list[int]:
    """Sandboxed processes orphaned to pid 1 (or to no parent)."""
    return [p for p, (pp, uid) in _processes().items() if uid in SANDBOX_UIDS and pp in (0, 1)]


def leftovers(root: int) -> list[int]:
    """Live descendants of ``root``, and sandboxed processes orphaned to pid 1."""
    return sorted(set(descendants(root) + orphans()))
