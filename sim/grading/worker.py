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
- ``--shm``: a memfd shared with the judge (``Channel``): the state of each control step
  and the command answered, with two sequence numbers.
- ``--bell-in`` / ``--bell-out``: doorbell pipes, rung only when the other side is
  asleep; a side that waits spins on the sequence number first, then sleeps on its bell.

Each control step: the judge writes (time, qpos, qvel, act) and bumps the request
number; the worker sets its own MjData to that state, runs ``mj_forward`` on its own
copy of the model, calls the law, writes the command and bumps the reply number.
"""

from __future__ import annotations

import argparse
import json
import linecache
import mmap
import os
import pickle
import struct
import sys
import traceback
import types
from typing import Any

# --- the shared channel (used by both sides) -------------------------------------------

SHM_SIZE = 1 << 16  # [bytes]
# int64 header slots
REQ, KIND, REP, STATUS, N_OUT = range(5)
HEADER = 8  # int64 slots before the float64 area
MAX_OUT = 256  # the most values one command may have
# request kinds
STEP, RESET = 1, 2
# reply status
OK, FAILED = 0, 1
class Channel:
    """Views on the shared memory: the header, the state area, the command area.

    Args:
        fd: the memfd (SHM_SIZE bytes).
        n_state: floats of one state: 1 + nq + nv + na.
    """

    def __init__(self, fd: int, n_state: int):
        if 8 * (HEADER + n_state + MAX_OUT) > SHM_SIZE:
            raise ValueError(f"a state of {n_state} numbers does not fit the channel")
        self.mm = mmap.mmap(fd, SHM_SIZE)
        self.header = memoryview(self.mm).cast("q")
        floats = memoryview(self.mm).cast("d")
        self.state = floats[HEADER:HEADER + n_state]
        self.out = floats[HEADER + n_state:HEADER + n_state + MAX_OUT]

    def close(self) -> None:
        """Release the views and the mapping."""
        for view in (self.header, self.state, self.out):
            view.release()
        self.mm.close()


def ring(bell: int) -> None:
    """Wake the other side: one byte on its bell (it waits on a blocking read of it)."""
    os.write(bell, b"!")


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
        while True:
            try:
                message = read_message(self.ctl_in)
            except EOFError:
                return
            model = pickle.loads(message["model"])
            data = mujoco.MjData(model)
            nq, nv, na = model.nq, model.nv, model.na
            channel = Channel(self.shm, 1 + nq + nv + na)
            state = np.asarray(channel.state)  # float64 views of the shared memory
            out = np.asarray(channel.out)
            qpos, qvel, act = state[1:1 + nq], state[1 + nq:1 + nq + nv], state[1 + nq + nv:]
            try:
                law = cls(model, message["setup"])
            except BaseException as exc:  # noqa: BLE001
                self.send(_error(exc, label, " (in __init__)"))
                continue
            self.send({"ok": True})
            self.serve(channel, int(message["seq"]), law, label, model, data, qpos, qvel, act,
                       out, state, mujoco.mj_forward)
            del out, state, qpos, qvel, act
            channel.close()

    def serve(self, channel: Channel, seen: int, law: Any, label: str, model: Any, data: Any,
              qpos: Any, qvel: Any, act: Any, out: Any, state: Any, forward: Any) -> None:
        """Answer requests after number ``seen``, until the judge sends a new variant."""
        header = channel.header
        bell = self.bell_in
        times = channel.state  # a memoryview: its item 0 is a float, read fast
        d_qpos, d_qvel, d_act, na = data.qpos, data.qvel, data.act, act.size  # views, once
        while True:
            want = seen + 1
            os.read(bell, 1)  # the judge rings once per request, and once for a new variant
            if header[REQ] != want:
                return  # no request: the judge has sent a control message
            seen = want
            kind = header[KIND]
            data.time = times[0]
            d_qpos[:] = qpos
            d_qvel[:] = qvel
            if na:
                d_act[:] = act
            forward(model, data)
            status, n = OK, 0
            try:
                if kind == RESET:
                    law.reset(model, data)
                else:
                    command = law(model, data)
                    n = len(command)
                    if n > MAX_OUT:
                        raise ValueError(f"expected at most {MAX_OUT} numbers, got {n}")
                    try:
                        out[:n] = command
                    except (TypeError, ValueError):
                        status = FAILED
                        self.send({"ok": False, "error": "expected a sequence of numbers",
                                   "where": label, "returned": _describe(command)})
            except BaseException as exc:  # noqa: BLE001 (SystemExit, MemoryError too)
                status = FAILED
                self.send(_error(exc, label))
            header[STATUS] = status
            header[N_OUT] = n
            header[REP] = seen
            ring(self.bell_out)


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
