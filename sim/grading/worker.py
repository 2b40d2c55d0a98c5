"""The law process of ``testbed grade``: it loads one law and answers commands.

This file is run on its own (``python -I -S worker.py``), with the standard library,
numpy and MuJoCo only, so that it runs in the law's sandbox (sim.grading.sandbox), which
holds none of the grader's files; ``--path`` puts the sandbox's /law and /site first on
its import path. Before it loads the law it installs its system-call allowlist
(``deny_processes``). The judge (sim.grading.remote) starts it with five file
descriptors:

- ``--ctl-in`` / ``--ctl-out``: the control pipes. Judge -> worker messages are pickled
  (the judge's own data: the law's source, the model, the setup); worker -> judge
  messages are one line of JSON each, so that nothing the law writes is unpickled by
  the judge.
- ``--shm``: a memfd shared with the judge, of a fixed binary layout (``SHM_SIZE``,
  ``slot_ints``, ``slot_floats``): per slot, the state of each control step, the command
  answered and its status; in the header, two sequence numbers.
- ``--bell-in`` / ``--bell-out``: doorbell sockets, rung once per round each way. While
  the judge finds cores to spare, it writes in the header (``SPIN``) how long each side
  polls its bell before sleeping on it (``await_ring``): on a virtual machine a core that
  sleeps halts, and its wake-up costs more than the other side's turn.

The law process holds up to MAX_SLOTS variants in lockstep, each in a slot of its own
(its own law instance, model and MjData). The slots are answered in LANES lanes, each a
range of slots with its own request and reply numbers, so that the judge can step one
lane's variants while the worker answers the other's (a pipeline on two cores). Each
request (one control step of every variant of a lane still running): the judge writes
each slot's (time, qpos, qvel, act) and what it wants of it (a step, the reset, or
nothing), the lane's slot range and its request number, and rings once; the worker reads
one ring per request and answers the oldest request not yet answered: slot after slot,
it sets that slot's MjData to its state, runs ``mj_step1`` on its own copy of the model
(the position and velocity stages: what the law sees in the judge's loop, which calls it
after mj_step1), calls the law, writes the command and the status; then it writes the
lane's reply number and rings back. A ring with no request waiting means that a control
message follows. A slot whose law raises or returns a bad command answers FAILED and
sends its reason, tagged with its slot, as one JSON line.
"""

from __future__ import annotations

import argparse
import json
import linecache
import mmap
import os
import pickle
import select
import struct
import sys
import time
import traceback
import types
from typing import Any

# --- the shared channel (used by both sides) -------------------------------------------

# A fixed binary layout in the memfd: an int64 header, then SLOT_INTS int64 per slot,
# then SLOT_FLOATS float64 per slot (its state, then at MAX_STATE its command). A slot
# holds one variant of a lockstep run: its own law instance and MjData in the worker.
MAX_SLOTS = 64  # variants in lockstep in one law process
MAX_STATE = 768  # the most numbers of one state: 1 + nq + nv + na
MAX_OUT = 256  # the most values one command may have
SLOT_INTS = 4
SLOT_FLOATS = MAX_STATE + MAX_OUT
# int64 header: per lane (at ``lane_ints(lane)``) its request and reply numbers and its
# slot range [LO, HI); then the slots answered so far (the judge's deadline runs per law
# call, whatever the lane).
LANES = 2
REQ, REP, LO, HI = range(4)
LANE_INTS = 4
DONE = LANES * LANE_INTS
SPIN = DONE + 1  # [us] how long the worker polls its bell before it sleeps (await_ring)
HEADER = 16  # int64 slots before the per-slot ints
# per-slot int64s: what the judge asks of it this round, and its answer
WANT, STATUS, N_OUT = range(3)
FLOATS_AT = 8 * (HEADER + MAX_SLOTS * SLOT_INTS)  # [bytes] the first slot's floats
SHM_SIZE = FLOATS_AT + 8 * MAX_SLOTS * SLOT_FLOATS  # [bytes]
# A slot's state: (time, qpos, qvel, act), mj_getState's and mj_setState's order for
# mjSTATE_TIME | mjSTATE_QPOS | mjSTATE_QVEL | mjSTATE_ACT (values of mujoco.mjtState).
STATE = 1 | 2 | 4 | 8
# [us] the longest a worker polls its bell before it sleeps on it (await_ring)
MAX_SPIN_US = 1000
# request kinds (WANT): none this round, a control step, the reset at t = 0
IDLE, STEP, RESET = 0, 1, 2
# reply status
OK, FAILED = 0, 1


def lane_ints(lane: int) -> int:
    """Index of lane ``lane``'s first int64 (its REQ) in the int64 view of the channel."""
    return lane * LANE_INTS


def slot_ints(slot: int) -> int:
    """Index of slot ``slot``'s first int64 in the int64 view of the channel."""
    return HEADER + slot * SLOT_INTS


def slot_floats(slot: int) -> int:
    """Index of slot ``slot``'s first float64 (its state) in the float64 view."""
    return FLOATS_AT // 8 + slot * SLOT_FLOATS


set_state: Any = None  # mujoco.mj_setState, once the worker has imported MuJoCo


def ring(bell: int) -> None:
    """Wake the other side: one byte on its bell (it waits on a blocking read of it)."""
    os.write(bell, b"!")


def await_ring(poller: Any, spin: float) -> None:
    """Poll a bell for up to ``spin`` [s]: return once a ring is in, or when time is up.

    The read that follows then finds its ring at once instead of sleeping. On a virtual
    machine a sleeping process's core halts, and its wake-up (the other core's
    interrupt) takes tens of us, more than the other side's whole turn; polling
    (a poll system call with no timeout each time, ``poller`` = select.poll() with the
    bell registered) keeps the core awake for that long at most. It reads nothing of the
    shared memory, so that the read alone orders the other side's writes before ours.
    """
    if spin > 0:
        poll, clock = poller.poll, time.perf_counter
        end = clock() + spin
        while not poll(0) and clock() < end:
            pass


def read_message(fd: int) -> Any:
    """One pickled message from the judge (4-byte length, then the pickle)."""
    head = _read_exactly(fd, 4)
    (size,) = struct.unpack("<I", head)
    return pickle.loads(_read_exactly(fd, size))


def _read_exactly(fd: int, size: int) -> bytes:
    chunks = []
    while size:
        chunk = os.read(fd, size)
        if not chunk:
            raise EOFError("the judge closed the control pipe")
        chunks.append(chunk)
        size -= len(chunk)
    return b"".join(chunks)


# --- the system calls a law may make --------------------------------------------------

# An allowlist (seccomp): files, memory, threads, time, signals to its own threads; any
# other call fails with EPERM. Absent: ptrace and process_vm_*, kill, tkill, socket,
# fork, vfork, execve, mount, bpf, ...; tgkill only with this process's own pid (raise,
# abort and pthread_kill reach its own threads, nothing else).
# clone is allowed with CLONE_THREAD (a thread of this process) only; clone3 (its flags
# are in memory, which seccomp cannot read) answers ENOSYS, so that the C library falls
# back to clone. Numbers from the kernel's unistd headers (x86_64: asm/unistd_64.h;
# aarch64: asm-generic/unistd.h).
_AUDIT_ARCH = {"x86_64": 0xC000003E, "aarch64": 0xC00000B7}
_ALLOWED = """read write readv writev pread64 pwrite64 preadv pwritev lseek close dup dup2 dup3
fcntl ioctl open openat stat fstat lstat newfstatat statx access faccessat faccessat2 readlink
readlinkat getdents64 getcwd chdir fchdir mkdir mkdirat unlink unlinkat rename renameat
renameat2 rmdir ftruncate truncate fsync fdatasync fchmod chmod fchmodat umask flock statfs
fstatfs utimensat mmap munmap mprotect mremap madvise brk msync mincore membarrier futex
set_robust_list get_robust_list rseq set_tid_address exit exit_group rt_sigaction
rt_sigprocmask rt_sigreturn sigaltstack getpid gettid getppid getuid geteuid
getgid getegid getgroups getresuid getresgid getpgrp getpgid getsid clock_gettime
clock_getres clock_nanosleep nanosleep gettimeofday time times getrusage sched_yield
sched_getaffinity getcpu getrandom uname sysinfo prlimit64 getrlimit poll ppoll select
pselect6 epoll_create1 epoll_ctl epoll_wait epoll_pwait pipe pipe2 eventfd2 prctl arch_prctl
get_mempolicy restart_syscall""".split()
_SYSCALLS = {
    "x86_64": {
        "read": 0, "write": 1, "readv": 19, "writev": 20, "pread64": 17, "pwrite64": 18,
        "preadv": 295, "pwritev": 296, "lseek": 8, "close": 3, "dup": 32, "dup2": 33,
        "dup3": 292, "fcntl": 72, "ioctl": 16, "open": 2, "openat": 257, "stat": 4,
        "fstat": 5, "lstat": 6, "newfstatat": 262, "statx": 332, "access": 21,
        "faccessat": 269, "faccessat2": 439, "readlink": 89, "readlinkat": 267,
        "getdents64": 217, "getcwd": 79, "chdir": 80, "fchdir": 81, "mkdir": 83,
        "mkdirat": 258, "unlink": 87, "unlinkat": 263, "rename": 82, "renameat": 264,
        "renameat2": 316, "rmdir": 84, "ftruncate": 77, "truncate": 76, "fsync": 74,
        "fdatasync": 75, "fchmod": 91, "chmod": 90, "fchmodat": 268, "umask": 95,
        "flock": 73, "statfs": 137, "fstatfs": 138, "utimensat": 280, "mmap": 9,
        "munmap": 11, "mprotect": 10, "mremap": 25, "madvise": 28, "brk": 12, "msync": 26,
        "mincore": 27, "membarrier": 324, "futex": 202, "set_robust_list": 273,
        "get_robust_list": 274, "rseq": 334, "set_tid_address": 218, "clone": 56,
        "clone3": 435, "exit": 60, "exit_group": 231, "rt_sigaction": 13,
        "rt_sigprocmask": 14, "rt_sigreturn": 15, "sigaltstack": 131, "tgkill": 234,
        "tkill": 200, "getpid": 39, "gettid": 186, "getppid": 110, "getuid": 102,
        "geteuid": 107, "getgid": 104, "getegid": 108, "getgroups": 115, "getresuid": 118,
        "getresgid": 120, "getpgrp": 111, "getpgid": 121, "getsid": 124,
        "clock_gettime": 228, "clock_getres": 229, "clock_nanosleep": 230, "nanosleep": 35,
        "gettimeofday": 96, "time": 201, "times": 100, "getrusage": 98, "sched_yield": 24,
        "sched_getaffinity": 204, "getcpu": 309, "getrandom": 318, "uname": 63,
        "sysinfo": 99, "prlimit64": 302, "getrlimit": 97, "poll": 7, "ppoll": 271,
        "select": 23, "pselect6": 270, "epoll_create1": 291, "epoll_ctl": 233,
        "epoll_wait": 232, "epoll_pwait": 281, "pipe": 22, "pipe2": 293, "eventfd2": 290,
        "prctl": 157, "arch_prctl": 158, "get_mempolicy": 239, "restart_syscall": 219,
    },
    "aarch64": {
        "read": 63, "write": 64, "readv": 65, "writev": 66, "pread64": 67, "pwrite64": 68,
        "preadv": 69, "pwritev": 70, "lseek": 62, "close": 57, "dup": 23, "dup3": 24,
        "fcntl": 25, "ioctl": 29, "openat": 56, "fstat": 80, "newfstatat": 79,
        "statx": 291, "faccessat": 48, "faccessat2": 439, "readlinkat": 78,
        "getdents64": 61, "getcwd": 17, "chdir": 49, "fchdir": 50, "mkdirat": 34,
        "unlinkat": 35, "renameat": 38, "renameat2": 276, "ftruncate": 46, "truncate": 45,
        "fsync": 82, "fdatasync": 83, "fchmod": 52, "fchmodat": 53, "umask": 166,
        "flock": 32, "statfs": 43, "fstatfs": 44, "utimensat": 88, "mmap": 222,
        "munmap": 215, "mprotect": 226, "mremap": 216, "madvise": 233, "brk": 214,
        "msync": 227, "mincore": 232, "membarrier": 283, "futex": 98,
        "set_robust_list": 99, "get_robust_list": 100, "rseq": 293, "set_tid_address": 96,
        "clone": 220, "clone3": 435, "exit": 93, "exit_group": 94, "rt_sigaction": 134,
        "rt_sigprocmask": 135, "rt_sigreturn": 139, "sigaltstack": 132, "tgkill": 131,
        "tkill": 130, "getpid": 172, "gettid": 178, "getppid": 173, "getuid": 174,
        "geteuid": 175, "getgid": 176, "getegid": 177, "getgroups": 158, "getresuid": 148,
        "getresgid": 150, "getpgid": 155, "getsid": 156, "clock_gettime": 113,
        "clock_getres": 114, "clock_nanosleep": 115, "nanosleep": 101,
        "gettimeofday": 169, "times": 153, "getrusage": 165, "sched_yield": 124,
        "sched_getaffinity": 123, "getcpu": 168, "getrandom": 278, "uname": 160,
        "sysinfo": 179, "prlimit64": 261, "getrlimit": 163, "ppoll": 73, "pselect6": 72,
        "epoll_create1": 20, "epoll_ctl": 21, "epoll_pwait": 22, "pipe2": 59,
        "eventfd2": 19, "prctl": 167, "get_mempolicy": 236, "restart_syscall": 128,
    },
}
_CLONE_THREAD = 0x00010000
_EPERM, _EAGAIN, _ENOSYS, _EFBIG = 1, 11, 38, 27
_OUTPUT_LIMIT = [0]  # [bytes] RLIMIT_FSIZE, for messages


def _bpf_program(arch: str, pid: int) -> list[tuple[int, int, int, int]]:
    """The seccomp filter as (code, jt, jf, k) instructions: the allowlist, else EPERM.

    ``pid``: this process's (the only one tgkill may signal).
    """
    ld, jeq, jset, ret = 0x20, 0x15, 0x45, 0x06  # BPF_LD|W|ABS, JMP|JEQ|K, JMP|JSET|K, RET|K
    allow, errno = 0x7FFF0000, 0x00050000
    nr = _SYSCALLS[arch]
    prog: list[tuple[int, int, int, int]] = [(ld, 0, 0, 4), (jeq, 1, 0, _AUDIT_ARCH[arch]),
                                             (ret, 0, 0, errno | _EPERM), (ld, 0, 0, 0)]
    # x32 system calls on x86_64 (bit 30 of the number) are another table: none allowed.
    prog.append((0x35, 0, 1, 0x40000000))  # JMP|JGE|K: nr >= 0x40000000 -> deny
    prog.append((ret, 0, 0, errno | _EPERM))
    prog += [(jeq, 0, 4, nr["tgkill"]), (ld, 0, 0, 16),  # args[0], low word: the tgid
             (jeq, 0, 1, pid), (ret, 0, 0, allow), (ret, 0, 0, errno | _EPERM)]
    for name in _ALLOWED:
        if name in nr:
            prog += [(jeq, 0, 1, nr[name]), (ret, 0, 0, allow)]
    prog += [(jeq, 0, 1, nr["clone3"]), (ret, 0, 0, errno | _ENOSYS)]
    prog += [(jeq, 0, 4, nr["clone"]), (ld, 0, 0, 16),  # args[0], low word: the flags
             (jset, 0, 1, _CLONE_THREAD), (ret, 0, 0, allow), (ret, 0, 0, errno | _EAGAIN)]
    prog.append((ret, 0, 0, errno | _EPERM))
    return prog


def deny_processes() -> str:
    """Allow this process the system calls of ``_ALLOWED`` only; returns how.

    The seccomp allowlist (it refuses processes, programs, ptrace, signals to other
    processes, sockets), and RLIMIT_NPROC = 0 where it applies (not to root, and not in
    the sandbox, whose uid's limit counts this process's threads). Returns what was
    installed, e.g. "seccomp allowlist, nproc".

    Raises:
        OSError: the kernel refused the filter, or the architecture has no table here.
    """
    import ctypes
    import platform
    import resource

    how = []
    if os.geteuid() != 0 and resource.getrlimit(resource.RLIMIT_NPROC)[1] == resource.RLIM_INFINITY:
        resource.setrlimit(resource.RLIMIT_NPROC, (0, 0))
        how.append("nproc")
    arch = platform.machine()
    if arch not in _SYSCALLS:
        raise OSError(_ENOSYS, f"no system-call table for {arch}")
    prog = _bpf_program(arch, os.getpid())

    class Filter(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte),
                    ("jf", ctypes.c_ubyte), ("k", ctypes.c_uint32)]

    class Program(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(Filter))]

    filters = (Filter * len(prog))(*[Filter(*ins) for ins in prog])
    program = Program(len(prog), filters)
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_void_p, ctypes.c_ulong,
                           ctypes.c_ulong]
    pr_set_no_new_privs, pr_set_seccomp, mode_filter = 38, 22, 2
    if libc.prctl(pr_set_no_new_privs, 1, None, 0, 0) != 0 or libc.prctl(
            pr_set_seccomp, mode_filter, ctypes.cast(ctypes.pointer(program),
                                                     ctypes.c_void_p), 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "seccomp filter refused")
    how.insert(0, "seccomp allowlist")
    return ", ".join(how)


# --- the worker side -------------------------------------------------------------------


def _describe(value: Any, limit: int = 200) -> str:
    try:
        text = repr(value)
    except Exception as exc:  # a law's object whose repr raises
        text = f"<unprintable {type(value).__name__}: {type(exc).__name__}>"
    return text if len(text) <= limit else text[:limit] + "..."


def _where(exc: BaseException, label: str) -> str:
    """``file:line`` of the innermost frame in the law's file (else the innermost)."""
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if f.filename == label]
    chosen = mine or frames
    return f"{chosen[-1].filename}:{chosen[-1].lineno}" if chosen else label


def _error(exc: BaseException, label: str, what: str = "") -> dict[str, Any]:
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, SystemExit):
        text = f"the law called sys.exit({exc.code!r})"
    elif isinstance(exc, MemoryError):
        text = "MemoryError: the law ran out of its memory limit"
    elif isinstance(exc, BlockingIOError) and getattr(exc, "errno", None) == _EAGAIN:
        text = f"{text} (the law may not start processes)"
    elif isinstance(exc, PermissionError) and getattr(exc, "errno", None) == _EPERM:
        text = f"{text} (a system call the law may not make, or a file it may not touch)"
    elif isinstance(exc, OSError) and getattr(exc, "errno", None) == _EFBIG:
        text = f"{text} (its output, or a file it wrote, passed {_OUTPUT_LIMIT[0]} bytes)"
    return {"ok": False, "error": text[:500] + what, "where": _where(exc, label)}


def load_law(message: dict[str, Any]) -> tuple[type, str]:
    """The law class of ``message``, and its label.

    ``source`` and ``label``: a FILE.py law, compiled under its own file name; or
    ``module``; then ``name``, the class.
    """
    name = message["name"]
    if message.get("source") is not None:
        label = message["label"]
        source = message["source"]
        # The source came through the pipe (the law's file may be unreadable here):
        # linecache serves it to tracebacks and inspect.
        linecache.cache[label] = (len(source), None, source.splitlines(True), label)
        module = types.ModuleType("testbed_law")
        module.__file__ = label
        sys.modules["testbed_law"] = module
        exec(compile(source, label, "exec"), module.__dict__)  # noqa: S102 (the law's own code, in its process)
    else:
        import importlib

        label = message["module"]
        module = importlib.import_module(label)
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        got = "nothing" if cls is None else type(cls).__name__
        raise LookupError(f"expected a class {name!r} in {label!r}, got {got}")
    for method in ("reset", "__call__"):
        if not callable(getattr(cls, method, None)) or (
                method == "__call__" and cls.__call__ is type.__call__):
            raise LookupError(f"expected class {name!r} in {label!r} to define "
                              f"{method}(model, data)")
    return cls, label


class Worker:
    """One law process: load, then per variant build the law and answer each step."""

    def __init__(self, args: argparse.Namespace):
        self.ctl_in, self.ctl_out = args.ctl_in, args.ctl_out
        self.bell_in, self.bell_out = args.bell_in, args.bell_out
        self.shm = args.shm

    def send(self, obj: dict[str, Any]) -> None:
        """One JSON line to the judge."""
        data = (json.dumps(obj) + "\n").encode()
        while data:
            data = data[os.write(self.ctl_out, data):]

    def main(self) -> None:
        """Serve until the judge closes the control pipe."""
        import mujoco
        import numpy as np

        first = read_message(self.ctl_in)
        try:
            how = deny_processes()
        except OSError as exc:
            self.send({"ok": False, "error": f"cannot forbid new processes: {exc}",
                       "where": "", "grader": True})
            return
        try:
            cls, label = load_law(first)
        except BaseException as exc:  # noqa: BLE001 (any failure of the law's import is reported)
            self.send(_error(exc, first.get("label", ""), ""))
            return
        self.send({"ok": True, "no_processes": how})
        global set_state
        set_state = mujoco.mj_setState
        mm = mmap.mmap(self.shm, SHM_SIZE)
        ints = memoryview(mm).cast("q")
        everything = np.frombuffer(mm, dtype=float)
        slots: list[Slot | None] = [None] * MAX_SLOTS
        while True:
            try:
                message = read_message(self.ctl_in)
            except EOFError:
                return
            k = int(message["slot"])
            if message.get("clear"):
                slots = [None] * MAX_SLOTS
            model = pickle.loads(message["model"])
            nq, nv, na = model.nq, model.nv, model.na
            slots[k] = None
            try:
                law = cls(model, message["setup"])
            except BaseException as exc:  # noqa: BLE001
                self.send({**_error(exc, label, " (in __init__)"), "slot": k})
            else:
                at = slot_floats(k)
                # float64 views of the shared memory: the state (mj_setState's order), the
                # command
                slots[k] = Slot(law, model, mujoco.MjData(model),
                                everything[at:at + 1 + nq + nv + na],
                                everything[at + MAX_STATE:at + SLOT_FLOATS], slot_ints(k))
                self.send({"ok": True, "slot": k})
            # Serving either way: the judge rings before its next message, or posts the
            # run's requests (a slot whose law failed is never asked).
            seq = int(message["seq"])  # every request after this message has a larger number
            self.serve(ints, [seq] * LANES, slots, label, mujoco.mj_step1)

    def serve(self, ints: Any, served: list[int], slots: list[Slot | None], label: str,
              forward: Any) -> None:
        """Answer requests, one per ring, until a ring comes with none: a control message.

        ``served``: each lane's last request answered. Each request: the oldest lane whose
        request number is past its ``served``; every slot of its range that the judge
        wants, in slot order, its state set, mj_step1, its law called, its command and
        status written; then the lane's reply number.
        """
        bell, bell_out, answer = self.bell_in, self.bell_out, self.answer
        lanes = [lane_ints(lane) for lane in range(LANES)]
        poller = select.poll()
        poller.register(bell, select.POLLIN)
        while True:
            await_ring(poller, min(max(ints[SPIN], 0), MAX_SPIN_US) * 1e-6)
            os.read(bell, 1)  # the judge rings once per request, and once for a message
            at, req, chosen = -1, 0, 0
            for lane, base in enumerate(lanes):  # the oldest request waiting
                r = ints[base + REQ]
                if r > served[lane] and (at < 0 or r < req):
                    at, req, chosen = base, r, lane
            if at < 0:
                return  # no request: the judge has sent a control message
            served[chosen] = req
            done = ints[DONE]
            for k in range(max(ints[at + LO], 0), min(ints[at + HI], MAX_SLOTS)):
                slot = slots[k]
                if slot is None:
                    continue
                s = slot.ints
                kind = ints[s + WANT]
                if kind == IDLE:
                    continue
                ints[s + STATUS], ints[s + N_OUT] = answer(slot, kind, label, k, forward)
                done += 1
                ints[DONE] = done
            ints[at + REP] = req
            ring(bell_out)

    def answer(self, slot: Slot, kind: int, label: str, k: int, forward: Any) -> tuple[int, int]:
        """One slot's law at its state: (status, values written)."""
        model, data, law, out = slot.model, slot.data, slot.law, slot.out
        set_state(model, data, slot.state, STATE)
        forward(model, data)
        try:
            if kind == RESET:
                law.reset(model, data)
                return OK, 0
            command = law(model, data)
            n = len(command)
            if n > MAX_OUT:
                raise ValueError(f"expected at most {MAX_OUT} numbers, got {n}")
            try:
                out[:n] = command
            except (TypeError, ValueError):
                self.send({"ok": False, "error": "expected a sequence of numbers",
                           "where": label, "returned": _describe(command), "slot": k})
                return FAILED, 0
            return OK, n
        except BaseException as exc:  # noqa: BLE001 (SystemExit, MemoryError too)
            self.send({**_error(exc, label), "slot": k})
            return FAILED, 0


class Slot:
    """One variant in the worker: its law, its model and MjData, its views of the channel."""

    __slots__ = ("law", "model", "data", "state", "out", "ints")

    def __init__(self, law: Any, model: Any, data: Any, state: Any, out: Any, ints: int):
        self.law, self.model, self.data, self.state, self.out = law, model, data, state, out
        self.ints = ints  # its first int64 in the channel (slot_ints)


def main(argv: list[str] | None = None) -> None:
    """Parse the descriptors, apply the limits the judge asked for, serve."""
    parser = argparse.ArgumentParser(prog="worker")
    for name in ("ctl-in", "ctl-out", "bell-in", "bell-out", "shm", "memory", "output"):
        parser.add_argument(f"--{name}", type=int, required=True)
    parser.add_argument("--path", default="", help="folders put first on the import path "
                        "(in the sandbox: the law's folder and the allowed packages)")
    args = parser.parse_args(argv)
    import resource

    sys.path[:0] = [p for p in args.path.split(os.pathsep) if p]
    # Before numpy and MuJoCo: their imports count against the address space too.
    resource.setrlimit(resource.RLIMIT_AS, (args.memory, args.memory))
    resource.setrlimit(resource.RLIMIT_FSIZE, (args.output, args.output))
    _OUTPUT_LIMIT[0] = args.output
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    Worker(args).main()


if __name__ == "__main__":
    main()
