"""The law process of ``testbed grade``: it loads one law and answers commands.

This file is run on its own (``python worker.py``), with the standard library, numpy and
MuJoCo only, so that ``--isolate`` can run it in a sandbox that holds none of the
grader's files. The judge (sim.grading.remote) starts it with five file descriptors:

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


# --- no new processes ------------------------------------------------------------------

# Syscall numbers per architecture (seccomp filter): those that start a process or run a
# program. clone is allowed with CLONE_THREAD (threads of the same process); clone3 (its
# flags are in memory, which seccomp cannot read) answers ENOSYS, so that the C library
# falls back to clone.
_AUDIT_ARCH = {"x86_64": 0xC000003E, "aarch64": 0xC00000B7}
_SYSCALLS = {
    "x86_64": {"clone": 56, "fork": 57, "vfork": 58, "execve": 59, "execveat": 322,
               "clone3": 435},
    "aarch64": {"clone": 220, "execve": 221, "execveat": 281, "clone3": 435},
}
_CLONE_THREAD = 0x00010000
_EAGAIN, _ENOSYS, _EFBIG = 11, 38, 27
_OUTPUT_LIMIT = [0]  # [bytes] RLIMIT_FSIZE, for messages


def _bpf_program(arch: str) -> list[tuple[int, int, int, int]]:
    """The seccomp filter as (code, jt, jf, k) instructions."""
    ld, jeq, jset, ret = 0x20, 0x15, 0x45, 0x06  # BPF_LD|W|ABS, JMP|JEQ|K, JMP|JSET|K, RET|K
    allow, errno = 0x7FFF0000, 0x00050000
    nr = _SYSCALLS[arch]
    denied = [nr[k] for k in ("fork", "vfork", "execve", "execveat") if k in nr]
    prog: list[tuple[int, int, int, int]] = [(ld, 0, 0, 4), (jeq, 1, 0, _AUDIT_ARCH[arch]),
                                             (ret, 0, 0, errno | _EAGAIN), (ld, 0, 0, 0)]
    # x32 system calls on x86_64 (bit 30 of the number) are another table: none allowed.
    prog.append((0x35, 0, 1, 0x40000000))  # JMP|JGE|K: nr >= 0x40000000 -> deny
    prog.append((ret, 0, 0, errno | _EAGAIN))
    for n in denied:
        prog += [(jeq, 0, 1, n), (ret, 0, 0, errno | _EAGAIN)]
    prog += [(jeq, 0, 1, nr["clone3"]), (ret, 0, 0, errno | _ENOSYS)]
    prog += [(jeq, 0, 4, nr["clone"]), (ld, 0, 0, 16),  # args[0], low word: the flags
             (jset, 0, 1, _CLONE_THREAD), (ret, 0, 0, allow), (ret, 0, 0, errno | _EAGAIN)]
    prog.append((ret, 0, 0, allow))
    return prog


def deny_processes() -> str:
    """Forbid this process to start processes or programs; returns how.

    RLIMIT_NPROC = 0 where it applies (not to root), and a seccomp filter on the
    architectures of ``_SYSCALLS``. Returns what was installed, e.g. "seccomp, nproc".
    """
    import ctypes
    import platform
    import resource

    how = []
    if os.geteuid() != 0:
        resource.setrlimit(resource.RLIMIT_NPROC, (0, 0))
        how.append("nproc")
    arch = platform.machine()
    if arch in _SYSCALLS:
        prog = _bpf_program(arch)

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
        how.append("seccomp")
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
    args = parser.parse_args(argv)
    import resource

    # Before numpy and MuJoCo: their imports count against the address space too.
    resource.setrlimit(resource.RLIMIT_AS, (args.memory, args.memory))
    resource.setrlimit(resource.RLIMIT_FSIZE, (args.output, args.output))
    _OUTPUT_LIMIT[0] = args.output
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    Worker(args).main()


if __name__ == "__main__":
    main()
