"""The law under test, run in a process of its own: ``LawProcess`` and ``RemoteLaw``.

The judge (this process) owns the physics: it steps MuJoCo and computes every check.
The law process (sim/grading/worker.py) only maps a state to a command. ``RemoteLaw``
is the judge's side of the sim.law contract, so ``sim.runner.run(scenario,
law=process.factory)`` runs a scenario with the law apart. A grade runs its variants in
lockstep (sim.grading.grade.run_lockstep): each variant's law is built in a slot of one
law process (``slot_factory``), and one round trip (``post`` then ``collect`` of a
``Lane``, a range of slots) answers every variant of the lane at its control step; with
two lanes the judge steps one lane's variants while the law process answers the other's,
and each side polls its bell before it sleeps while cores are to spare (``_pace``).
A variant whose law fails stops alone, and a process that fails fails every variant it
held, each with the reason. Nothing the law process
writes reaches the judge except its commands (floats in shared memory, checked by the
judge's actuation like any law's) and, when it fails, a one-line JSON reason of bounded
size and depth.

By default the law process runs in a sandbox (sim.grading.sandbox): its own PID, mount,
network and IPC namespaces, another uid (or a user namespace), a root holding only the
system, Python, numpy, MuJoCo and the law's folder (read-only), a private tmpfs capped in
bytes and files, and a system-call allowlist. ``trusted=True`` (``--trusted``) runs it
as the judge's user with the judge's import path (a teacher's own laws, or a
``package.module:Class`` law, which is the grader's own code).

Limits of a law process (``Limits``; kernel-enforced where marked):

- wall time per law call (one slot of a round), and per variant (the variants of a
  lockstep run share theirs); wall time to load and build the law;
- CPU time per variant, shared the same way (of the process and its threads, read from
  /proc by the judge);
- memory: RLIMIT_AS (kernel); files: a tmpfs of ``tmp_bytes`` and ``tmp_files`` (kernel);
- threads: RLIMIT_NPROC of its own uid (kernel, sandbox as root);
- no processes, programs, ptrace or sockets: the allowlist (kernel);
- output: stdout and stderr go to a file of the judge capped by RLIMIT_FSIZE, which also
  caps any one file the law writes (kernel).

The judge never blocks on the law process: every read and write has a deadline, the
shared memory is sealed against resizing, and any exit status or signal is a reason. A
law that passes a limit, crashes or exits is killed (its namespace) and the run fails
with a sim.law.LawError that says why ("timed out after 2 s"); the next run starts a
fresh process.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import importlib.util
import json
import math
import mmap
import os
import pickle
import select
import shutil
import signal
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

import mujoco
import numpy as np

from sim.errors import ScenarioError
from sim.grading import sandbox as sb
from sim.grading import worker as w
from sim.law import LawError
from sim.law_failures import check_command
from sim.law_loading import split_spec
from sim.untrusted_text import QUOTED_LIMIT, quote

WORKER = Path(w.__file__).resolve()
SANDBOX = Path(sb.__file__).resolve()
_MAX_LINE = 1 << 16  # [bytes] longest JSON line read from a law process
_MAX_DEPTH = 4  # deepest nesting of brackets in a reply (the worker's are flat)
_CLK_TCK = os.sysconf("SC_CLK_TCK")
# Control steps between two reads of the law process's CPU time and the variant's clock.
_CHECK_EVERY = 1024
# [us] how long each side polls its bell before it sleeps, while cores are to spare
# (LawProcess._pace): a round trip's length, about, so that the answer is caught awake.
SPIN_US = 200
_PACE_EVERY = 64  # rounds between two looks at the machine's load (LawProcess._pace)
# [ms] a wait for an answer looks at the clock, the budget and the process this often
_NAP_MS = 20
# The packages of the law's import path in the sandbox (with their vendored libraries,
# NAME.libs), beside the standard library: numpy, and MuJoCo with what it imports.
LAW_PACKAGES = ("numpy", "mujoco", "glfw")
_UID_BASE = 0x40000  # sandbox uid = this + the sandbox launcher's pid (unique while alive)
# A user namespace even as root (the judge's uid mapped to its root, every capability
# dropped) instead of another uid: the way of a judge that is not root.
USER_NAMESPACE = False


@dataclass(frozen=True)
class Limits:
    """What one law process may use.

    Attributes:
        step: [s] wall time of one law call (a control step, or ``reset``, of one
            variant: in a round of many, each slot's).
        load: [s] wall time to import the law, and to build it for a variant (__init__).
        variant: [s] wall time of one variant's run (a lockstep run of k variants has
            k times this, for all of them together).
        cpu: [s] CPU time of the law process per variant (shared as ``variant`` is).
        memory: [bytes] address space of the law process (RLIMIT_AS).
        output: [bytes] its stdout + stderr, and any one file it writes (RLIMIT_FSIZE).
        tmp_bytes: [bytes] all the files it writes (its tmpfs, sandbox only).
        tmp_files: files and folders it may create (its tmpfs, sandbox only).
        threads: threads of the law process (RLIMIT_NPROC of its uid, sandbox as root).
        law_file: [bytes] largest law file read.
    """

    step: float = 2.0
    load: float = 10.0
    variant: float = 120.0
    cpu: float = 120.0
    memory: int = 2 << 30
    output: int = 1 << 20
    tmp_bytes: int = 16 << 20
    tmp_files: int = 256
    threads: int = 16
    law_file: int = 1 << 20


class LoadError(ScenarioError):
    """The law cannot be loaded (exit status 2): no such file, an import error, no class."""


class SandboxError(ScenarioError):
    """The machine cannot make the law's sandbox (exit status 2): grading refuses."""


class _Failed(Exception):
    """The law process failed: a reason, and whether the process must be killed."""

    def __init__(self, reason: str, *, where: str = "", returned: str = "", kill: bool = True):
        super().__init__(reason)
        self.reason, self.where, self.returned, self.kill = reason, where, returned, kill


def signal_name(number: int) -> str:
    """``SIGBUS``, ``SIGRTMIN+6``, ``SIG32`` (the C library's own): the name of any number."""
    with contextlib.suppress(ValueError):
        return signal.Signals(number).name
    if signal.SIGRTMIN <= number <= signal.SIGRTMAX:
        return f"SIGRTMIN+{number - signal.SIGRTMIN}"
    return f"SIG{number}"


def ended(code: int, output_limit: int) -> str:
    """Why a law process ended, from its exit status (``-N``: killed by signal N)."""
    if code >= 0:
        return f"the law process exited with status {code}"
    n = -code
    why = {int(signal.SIGXFSZ): f"its output or a file passed {output_limit} bytes",
           int(signal.SIGXCPU): "it passed its CPU time limit"}.get(n)
    head = f"the law process was killed by signal {n} ({signal_name(n)})"
    return f"{head}: {why}" if why else head


def read_law_file(path: Path, cap: int) -> str:
    """The text of a law file: one regular file of one name, of at most ``cap`` bytes.

    Not a symbolic link, a hard link (a second name of a file elsewhere), a FIFO or a
    device.

    Opened once, without following a link and without blocking (a FIFO opens at once and
    is refused by its type).

    Raises:
        LoadError: anything else, with what was found.
    """
    source = str(path)
    flags = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if path.is_symlink():
            raise LoadError("expected a regular file, got a symbolic link", source=source) from None
        raise LoadError(f"cannot read the law file: {exc.strerror}", source=source) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a folder"
                    if stat.S_ISDIR(st.st_mode) else "a device or socket")
            raise LoadError(f"expected a regular file, got {kind}", source=source)
        if st.st_nlink > 1:  # another name of a file elsewhere (outside the folder, maybe)
            raise LoadError(f"expected a regular file of one name, got a hard link "
                            f"({st.st_nlink} names)", source=source)
        chunks, size = [], 0
        while size <= cap:
            chunk = os.read(fd, cap + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > cap:
            raise LoadError(f"expected a law file of at most {cap} bytes, got more",
                            source=source)
    except OSError as exc:
        raise LoadError(f"cannot read the law file: {exc.strerror}", source=source) from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError:
        raise LoadError("cannot read the law file: expected UTF-8 text", source=source) from None


def judge_undumpable() -> None:
    """Make this process non-dumpable: no ptrace, no /proc/PID/mem for its own user."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong,
                           ctypes.c_ulong]
    libc.prctl(sb.PR_SET_DUMPABLE, 0, 0, 0, 0)


@cache
def law_binds() -> tuple[tuple[str, str], ...]:
    """(source, target) read-only binds of the sandbox but the law's own folder.

    The system (/usr and the loader's folders), Python's prefix, and each package of
    LAW_PACKAGES (and NAME.libs beside it) at /site/NAME; never the grader's packages.
    """
    binds: dict[str, str] = {}
    for top in ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.isdir(top) and not os.path.islink(top):
            binds[top] = top
    prefix = os.path.realpath(sys.base_prefix)
    if not any(prefix == t or prefix.startswith(t + "/") for t in binds):
        binds[prefix] = prefix
    for name in LAW_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        folder = Path(next(iter(spec.submodule_search_locations))).resolve()
        binds[str(folder)] = f"/site/{name}"
        libs = folder.with_name(f"{name}.libs")
        if libs.is_dir():
            binds[str(libs)] = f"/site/{name}.libs"
    binds[str(WORKER)] = "/grader/worker.py"
    return tuple(binds.items())


class LawProcess:
    """One law process serving variants one after another.

    Args:
        spec: ``FILE.py:Class`` (relative to the working folder) or
            ``package.module:Class`` (always trusted: the grader's own code).
        limits: the process's limits.
        trusted: run it without the sandbox (as the judge's user, the judge's import
            path); for laws the teacher trusts.
        isolate: accepted for compatibility, ignored (the sandbox is the default).
        share_folder: the sandbox shows the law's whole folder at /law (a student's own
            folder, for helper modules); False shows its file alone (a folder of
            submissions: no law reads another's).

    Raises:
        LoadError: the spec is malformed, the file is missing or not a regular file,
            or the law cannot be imported (with the law's own error).
        SandboxError: the machine cannot make the sandbox (what is missing).
    """

    def __init__(self, spec: str, *, limits: Limits | None = None, trusted: bool = False,
                 isolate: bool = False, share_folder: bool = True,
                 spin_us: int = SPIN_US):
        del isolate
        self.spec = spec
        self.spin_us = spin_us
        self.limits = limits or Limits()
        try:
            target, self.name = split_spec(spec)
        except ValueError as exc:
            raise LoadError(str(exc), source=spec) from None
        if target.endswith(".py"):
            path = Path(target)
            source = read_law_file(path, self.limits.law_file)
            self.label = str(path)
            resolved = path.parent.resolve() / path.name
            self.folder = str(resolved.parent)
            self._law_bind: tuple[str, str] | None = ((self.folder, "/law") if share_folder else
                              (str(resolved), f"/law/{path.name}"))
            self._load = {"source": source, "label": self.label, "name": self.name}
        else:  # the grader's own installed code: it needs the grader's import path
            trusted = True
            self.label = target
            self.folder = ""
            self._law_bind = None
            self._load = {"module": target, "name": self.name}
        self.trusted = trusted
        self.isolation = ("none (trusted: the law runs as the grader's user)" if trusted else
                          "sandbox (namespaces, its own uid, system-call allowlist)")
        self.proc: subprocess.Popen[bytes] | None = None
        self.outputs: list[str] = []  # what earlier processes of this law printed
        self.generation = 0  # processes started so far
        self.failure = ""  # why the last process was killed ("" while none was)
        judge_undumpable()
        self._start()

    # --- process life -------------------------------------------------------------

    def _command(self, args: list[str], status_w: int, child_fds: tuple[int, ...],
                 env: dict[str, str]) -> list[str]:
        """The command line of the law process: the sandbox launcher, or the worker."""
        python = os.path.realpath(getattr(sys, "_base_executable", sys.executable))
        if self.trusted:
            env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
            return [sys.executable, str(WORKER), *args]
        root = self._tmp / "root"
        root.mkdir()
        binds = [*law_binds(), *([self._law_bind] if self._law_bind else [])]
        lim = self.limits
        cfg = {"judge": os.getpid(), "status_fd": status_w, "fds": list(child_fds),
               "root": str(root), "binds": binds, "uid_base": _UID_BASE,
               "user_namespace": USER_NAMESPACE,
               "tmp_bytes": lim.tmp_bytes, "tmp_files": lim.tmp_files,
               "rlimits": {"RLIMIT_CORE": 0, "RLIMIT_NOFILE": 64, "RLIMIT_MSGQUEUE": 0,
                           "RLIMIT_MEMLOCK": 0},
               "threads": lim.threads, "env": {**env, "TMPDIR": "/tmp"},
               "argv": [python, "-I", "-S", "/grader/worker.py", *args,
                        f"--path=/law{os.pathsep}/site"]}
        return [python, "-I", "-S", str(SANDBOX), json.dumps(cfg)]

    def _start(self) -> None:
        self._tmp = Path(tempfile.mkdtemp(prefix="testbed-grade-"))
        self._log_path = self._tmp / "output.txt"
        log = open(self._log_path, "wb")  # noqa: SIM115 (handed to the child, closed below)
        ctl_in_r, ctl_in_w = os.pipe()
        ctl_out_r, ctl_out_w = os.pipe()
        for fd in (ctl_in_w, ctl_out_r):  # the judge's ends never block
            os.set_blocking(fd, False)
        # Bells: socket pairs, so that the judge's blocking read of the answer has a
        # kernel time-out (SO_RCVTIMEO): one system call per wait.
        bell_in_w, bell_in_r = _socketpair()  # judge -> worker
        bell_out_r, bell_out_w = _socketpair()  # worker -> judge
        os.set_blocking(bell_in_w, False)
        # Sealed: the law process can neither shrink it (a SIGBUS in the judge) nor grow it.
        shm = os.memfd_create("testbed-law", os.MFD_ALLOW_SEALING | os.MFD_CLOEXEC)
        os.ftruncate(shm, w.SHM_SIZE)
        fcntl.fcntl(shm, fcntl.F_ADD_SEALS,
                    fcntl.F_SEAL_SHRINK | fcntl.F_SEAL_GROW | fcntl.F_SEAL_SEAL)
        status_r, status_w = os.pipe()
        os.set_blocking(status_r, False)
        child_fds = (ctl_in_r, ctl_out_w, bell_in_r, bell_out_w, shm)
        args = [f"--ctl-in={ctl_in_r}", f"--ctl-out={ctl_out_w}", f"--bell-in={bell_in_r}",
                f"--bell-out={bell_out_w}", f"--shm={shm}",
                f"--memory={self.limits.memory}", f"--output={self.limits.output}"]
        # MUJOCO_GL=disable: MuJoCo's import loads no OpenGL back-end (glfw and the search
        # for its library were 0.2-0.3 s of every law process's start); a law only maps a
        # state to a command and has no display to render to.
        env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1", "HOME": "/nonexistent",
               "MUJOCO_GL": "disable"}
        cmd = self._command(args, status_w, child_fds, env)
        if self.trusted:
            work = self._tmp / "work"
            work.mkdir()
        try:
            self.proc = subprocess.Popen(
                cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                cwd=work if self.trusted else "/", env=env,
                pass_fds=(*child_fds, status_w), start_new_session=True)
        finally:
            log.close()
            for fd in (*child_fds[:4], status_w):
                os.close(fd)
        self._status = status_r
        self._law_pid = None if not self.trusted else self.proc.pid
        self._law_pidfd: int | None = None
        self._ctl_in, self._ctl_out = ctl_in_w, ctl_out_r
        self._bell_in, self._bell_out = bell_in_w, bell_out_r
        self._poller = select.poll()
        self._poller.register(bell_out_r, select.POLLIN)
        self._spin = 0.0  # [s] how long _wait polls the bell (_pace)
        nap = struct.pack("ll", 0, _NAP_MS * 1000)  # struct timeval
        socket.socket(fileno=os.dup(bell_out_r)).setsockopt(socket.SOL_SOCKET,
                                                            socket.SO_RCVTIMEO, nap)
        self._serving = False
        self._rounds = 0
        self._shm = shm
        self._buffer = b""
        self.mm = mmap.mmap(shm, w.SHM_SIZE)
        self.header = memoryview(self.mm).cast("q")
        self._floats = np.frombuffer(self.mm, dtype=float)
        # Views of every slot at once: what the judge asks of it (WANT), the answer's status
        # and length (STATUS, N_OUT), its command; read with one array operation per lane.
        slot_ints = np.frombuffer(self.mm, dtype=np.int64, count=w.FLOATS_AT // 8)[w.HEADER:]
        self._slot_ints = slot_ints.reshape(-1, w.SLOT_INTS)  # (slots, SLOT_INTS)
        self._want = self._slot_ints[:, w.WANT]
        self._rows = self._floats[w.FLOATS_AT // 8:].reshape(-1, w.SLOT_FLOATS)  # (slots, ...)
        self._outs = self._rows[:, w.MAX_STATE:]
        self.seq = 0
        self._pace()
        self._cpu_start = 0.0
        self._deadline = math.inf
        self._budget = (self.limits.variant, self.limits.cpu)
        self.generation += 1  # the slots of an earlier process are gone with it
        self.failure = ""
        try:
            if not self.trusted:
                self._law_pid = self._read_status(self.limits.load, "while starting")
                self._law_pidfd = _pidfd(self._law_pid)
            self._send(self._load, self.limits.load)
            reply = self._reply(self.limits.load, "while loading")
        except _Failed as exc:
            said = self._closed_output().strip().splitlines()
            refusal = [line for line in said if line.startswith("sandbox: ")]
            if refusal:
                raise SandboxError(f"cannot make the law's sandbox here ({refusal[-1][9:]}); "
                                   "grade only laws you trust with --trusted",
                                   source=self.label) from None
            tail = f" (its last output: {_text(said[-1], 300)})" if said else ""
            raise LoadError(f"cannot load the law: {exc.reason}{tail}", source=self.label) from None
        if not reply.get("ok"):
            self._closed_output()
            if reply.get("grader"):
                raise SandboxError(f"cannot make the law's sandbox here "
                                   f"({_text(reply.get('error'))})", source=self.label)
            raise LoadError(f"cannot load the law: {_text(reply.get('error'))}",
                            source=self.label)

    def _closed_output(self) -> str:
        """Close the process; what it printed."""
        self.close()
        return self.outputs[-1] if self.outputs else ""

    def _read_status(self, timeout: float, when: str) -> int:
        """One int64 of the sandbox launcher's status pipe (the law's pid) within timeout."""
        deadline = time.monotonic() + timeout
        data = b""
        while len(data) < 8:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Failed(f"timed out after {timeout:g} s {when}")
            ready, _, _ = select.select([self._status], [], [], min(left, 0.05))
            if ready:
                chunk = os.read(self._status, 8 - len(data))
                if not chunk:
                    raise _Failed(self._death(f" {when}"))
                data += chunk
        return int(struct.unpack("<q", data)[0])

    @property
    def alive(self) -> bool:
        """The process is running."""
        return self.proc is not None and self._ended(0.0) is None

    def _ended(self, timeout: float) -> int | None:
        """The process's exit code once it ended, waiting up to ``timeout`` s; None while it runs.

        The code is Popen's: -N for signal N. The process is not reaped here: only
        ``close`` reaps it, after its group was killed, so that its pid, which is its
        group's id, cannot have gone to another process when the group is signalled.
        """
        assert self.proc is not None
        deadline = time.monotonic() + timeout
        while True:
            try:
                info = os.waitid(os.P_PID, self.proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
            except ChildProcessError:  # reaped already (close)
                return self.proc.returncode if self.proc.returncode is not None else -signal.SIGKILL
            if info is not None:
                killed = info.si_code in (os.CLD_KILLED, os.CLD_DUMPED)
                return -info.si_status if killed else info.si_status
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            time.sleep(min(left, 0.005))

    def close(self) -> None:
        """Kill the process (its namespace or group), keep what it printed, delete its folders."""
        if self.proc is not None:
            if self._law_pidfd is not None:
                # Process 1 of the law's PID namespace: the kernel kills the rest with it,
                # and the launcher, which waits for it, ends then. Signalled through its
                # pidfd, opened when its pid was read: a pid that a dead process freed can
                # name another process, a pidfd cannot.
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    signal.pidfd_send_signal(self._law_pidfd, signal.SIGKILL)
                os.close(self._law_pidfd)
                self._law_pidfd = None
                self._ended(2.0)
            # The launcher is not reaped yet (``_ended``): its pid, the group's id, is still
            # this process's child's.
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            self.proc = None
            # The mapping goes with its last view (a RemoteLaw may still hold one).
            self.header.release()
            self.failure = self.failure or "the law process was stopped"
            for fd in (self._ctl_in, self._ctl_out, self._bell_in, self._bell_out, self._shm,
                       self._status):
                os.close(fd)
            try:
                with open(self._log_path, "rb") as log:
                    said = log.read(self.limits.output)
                self.outputs.append(said.decode(errors="replace"))
            except OSError:
                pass
            shutil.rmtree(self._tmp, ignore_errors=True)

    def restart(self) -> None:
        """A fresh process (after a failure that killed the last one)."""
        self.close()
        self._start()

    def __enter__(self) -> LawProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- messages -----------------------------------------------------------------

    def _send(self, obj: dict[str, Any], timeout: float) -> None:
        """One pickled message (4-byte length first), written within ``timeout`` [s]."""
        data = pickle.dumps(obj)
        view = memoryview(struct.pack("<I", len(data)) + data)
        deadline = time.monotonic() + timeout
        poller = select.poll()
        poller.register(self._ctl_in, select.POLLOUT)
        while view:
            try:
                view = view[os.write(self._ctl_in, view):]
                continue
            except BlockingIOError:
                pass
            except BrokenPipeError:
                raise _Failed(self._death("")) from None
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Failed(f"timed out after {timeout:g} s: it does not read its messages")
            if not poller.poll(min(left, 0.05) * 1e3) and not self.alive:
                raise _Failed(self._death(""))

    def _reply(self, timeout: float, when: str) -> dict[str, Any]:
        """One JSON line from the process within ``timeout`` [s].

        Its content is the law's process's: only a flat dict of plain values, of at most
        _MAX_LINE bytes and _MAX_DEPTH levels, is accepted.
        """
        deadline = time.monotonic() + timeout
        poller = select.poll()
        poller.register(self._ctl_out, select.POLLIN)
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Failed(f"timed out after {timeout:g} s {when}")
            if poller.poll(min(left, 0.05) * 1e3):
                try:
                    chunk = os.read(self._ctl_out, _MAX_LINE)
                except BlockingIOError:
                    continue
                if not chunk:
                    raise _Failed(self._death(f" {when}"))
                self._buffer += chunk
                if len(self._buffer) > _MAX_LINE and b"\n" not in self._buffer[:_MAX_LINE]:
                    raise _Failed(f"sent an answer of more than {_MAX_LINE} bytes {when}")
            elif not self.alive:
                raise _Failed(self._death(f" {when}"))
        line, _, self._buffer = self._buffer.partition(b"\n")
        reply = _parse_reply(line)
        if reply is None:
            raise _Failed(f"sent an answer that is not the worker's {when}")
        return reply

    def _death(self, when: str) -> str:
        """Why the process ended: its exit status or signal."""
        assert self.proc is not None
        code = self._ended(1.0)
        if code is None:
            return f"stopped answering{when}"
        if code == sb.FAILED and not self.trusted:
            return f"its sandbox could not be made{when}"
        return ended(code, self.limits.output) + when

    # --- variants in lockstep -------------------------------------------------------

    def factory(self, model: mujoco.MjModel, setup: dict[str, Any]) -> RemoteLaw:
        """The sim.law factory of one variant alone: its law built in slot 0.

        Raises:
            LawError: the law's __init__ raised, or the process failed (it is then killed).
        """
        law = self.build(0, model, setup, clear=True)
        self.begin(1)
        return law

    def slot_factory(self, slot: int) -> Any:
        """The sim.law factory of variant ``slot`` of a lockstep run (slot 0 clears the rest).

        After the run's laws are built, ``begin`` starts its budgets; each round of
        ``exchange`` then answers every variant's step at once.
        """
        def factory(model: mujoco.MjModel, setup: dict[str, Any]) -> RemoteLaw:
            return self.build(slot, model, setup, clear=slot == 0)

        factory.__module__, factory.__qualname__ = __name__, f"slot{slot}"
        return factory

    def build(self, slot: int, model: mujoco.MjModel, setup: dict[str, Any], *,
              clear: bool) -> RemoteLaw:
        """Build the law in ``slot`` for this model and setup (``clear``: drop the others).

        Raises:
            LawError: the law's __init__ raised, or the process failed (it is then killed).
        """
        if not 0 <= slot < w.MAX_SLOTS:
            raise ValueError(f"expected a slot in [0, {w.MAX_SLOTS}), got {slot}")
        n_state = mujoco.mj_stateSize(model, w.STATE)  # 1 + nq + nv + na
        if n_state > w.MAX_STATE:
            raise LawError(f"the model's state has {n_state} numbers, more than the "
                           f"{w.MAX_STATE} a law process takes", where=self.label)
        if not self.alive:
            if clear or self.generation == 0:
                self.restart()
            else:  # the run's earlier slots died with the process: this one fails too
                raise LawError(self.failure or "the law process was stopped", where=self.label)
        try:
            self._send({"slot": slot, "clear": clear, "model": pickle.dumps(model),
                        "setup": setup, "seq": self.seq}, self.limits.load)
            if self._serving:  # it waits on its bell for a round: wake it to read this
                with contextlib.suppress(BlockingIOError):  # a full bell wakes it too
                    w.ring(self._bell_in)
            self._serving = False
            reply = self._reply(self.limits.load, "in __init__")
            if reply.get("slot") != slot:
                raise _Failed("sent an answer that is not the worker's in __init__")
        except _Failed as exc:
            self._kill(exc.reason)
            raise LawError(exc.reason, where=self.label) from None
        self._serving = True
        if not reply.get("ok"):
            raise LawError(_text(reply.get("error")), where=_text(reply.get("where")) or self.label)
        return RemoteLaw(self, model, slot)

    def begin(self, variants: int) -> None:
        """Start the budgets of a run of ``variants`` variants in lockstep.

        Wall and CPU time: Limits.variant and Limits.cpu per variant, for the run.
        """
        self._budget = (self.limits.variant * variants, self.limits.cpu * variants)
        self._cpu_start = self.cpu_time()
        self._deadline = time.monotonic() + self._budget[0]

    def _kill(self, reason: str) -> None:
        """Kill the process for ``reason``: every slot it held fails with it."""
        self.failure = reason
        self.close()
        self.failure = reason

    def cpu_time(self) -> float:
        """[s] CPU time of the process and its descendants (user + system), from /proc."""
        if self.proc is None or self._law_pid is None:
            return 0.0
        total, todo = 0.0, [self._law_pid]
        while todo:
            pid = todo.pop()
            try:
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                total += (int(fields[11]) + int(fields[12])) / _CLK_TCK
                for task in Path(f"/proc/{pid}/task").iterdir():
                    todo += [int(c) for c in (task / "children").read_text().split()]
            except (OSError, ValueError, IndexError):
                continue
        return total

    def _pace(self) -> None:
        """Poll the bells (both sides) only while no other task is ready to run for a core.

        Polling for ``spin_us`` before sleeping keeps a core from halting between the
        turns (on a virtual machine its wake-up costs tens of us: most of a round trip).
        But a poller takes the core from any other task ready to run, and the round
        trip gets slower than sleeping (two grades at once on two cores took half as
        long again): so it polls only while the machine's running tasks other than the
        judge and its law process (``_cores_to_spare``) leave a core to each of them.
        """
        spin = self.spin_us if self.spin_us > 0 and _cores_to_spare(self._law_pid) else 0
        self._spin = min(spin, w.MAX_SPIN_US) * 1e-6
        self.header[w.SPIN] = spin

    def check_budget(self) -> None:
        """Raise _Failed if the run passed its wall or CPU time (or the process died)."""
        if time.monotonic() > self._deadline:
            raise _Failed(f"passed its wall time of {self._budget[0]:g} s for the run")
        if self.cpu_time() - self._cpu_start > self._budget[1]:
            raise _Failed(f"passed its CPU time of {self._budget[1]:g} s for the run")
        if not self.alive:
            raise _Failed(self._death(""))

    def answer_rows(self, laws: Sequence[RemoteLaw], slots: np.ndarray | slice, kind: int,
                    time: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray
                    ) -> tuple[np.ndarray, dict[int, LawError]]:
        """One round trip for the laws of ``laws`` (in slot order), row i at state row i.

        ``slots``: their slots (int64, increasing), or the slice of them when they are
        consecutive. The states of a batch (sim.batched.commanded): ``time`` (n,),
        ``qpos`` (n, nq), ``qvel`` (n, nv), ``act`` (n, na), written into the slots'
        states in one pass (mj_getState's order); every slot is asked for ``kind``
        (worker.STEP or worker.RESET). The statuses, lengths and commands are copied out
        of the shared memory at once, as ``collect`` copies them. (``post_rows`` then
        ``collect_rows`` on lane 0.)

        Returns:
            The commands (n, nu) (nu of the first law's model; a row that failed: zeros),
            and the failures, row -> LawError: the law's own (its reason, in slot order),
            a command of another length (sim.law_failures.check_command's, as the loop's
            actuation words it), or, when the process fails (times out, dies, passes its
            budget; it is then killed), every row's, with the reason.
        """
        seq = self.post_rows(0, laws, slots, kind, time, qpos, qvel, act)
        return self.collect_rows(0, laws, slots, kind, seq)

    def post_rows(self, lane: int, laws: Sequence[RemoteLaw], slots: np.ndarray | slice,
                  kind: int, time: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
                  act: np.ndarray) -> int:
        """Send lane ``lane``'s request of ``answer_rows``: the rows' states, ``kind``.

        The slots of the two lanes' requests in flight are disjoint: each lane asks only
        the slots of its own range (its first law's slot to its last's). Returns the
        request's number for ``collect_rows``, or 0 when nothing was sent (the process is
        gone or was killed here: collect_rows then fails every row with the reason).
        """
        if self.proc is None or not laws or laws[0].generation != self.generation:
            return 0
        nq, nv = qpos.shape[1], qvel.shape[1]
        rows = self._rows
        rows[slots, 0] = time
        rows[slots, 1:1 + nq] = qpos
        rows[slots, 1 + nq:1 + nq + nv] = qvel
        if act.shape[1]:
            rows[slots, 1 + nq + nv:1 + nq + nv + act.shape[1]] = act
        lo, hi = laws[0].slot, laws[-1].slot + 1
        want = self._want
        if not (isinstance(slots, slice) and (slots.start, slots.stop) == (lo, hi)):
            want[lo:hi] = w.IDLE  # the lane's slots that are not asked this time
        want[slots] = kind
        header, at = self.header, w.lane_ints(lane)
        header[at + w.LO], header[at + w.HI] = lo, hi
        seq = self.seq = self.seq + 1
        header[at + w.REQ] = seq
        try:
            w.ring(self._bell_in)
        except BlockingIOError:  # its bell is full: it reads no requests
            self._kill("stopped reading its requests")
            return 0
        except OSError:  # it ended
            self._kill(self._death(""))
            return 0
        return seq

    def collect_rows(self, lane: int, laws: Sequence[RemoteLaw], slots: np.ndarray | slice,
                     kind: int, seq: int) -> tuple[np.ndarray, dict[int, LawError]]:
        """Wait for the answer ``seq`` of lane ``lane`` (``post_rows``): ``answer_rows``'s result.

        The lanes' answers are collected in the order their requests were posted (the
        worker answers them in that order, and sends the reasons of failed slots so).
        """
        n = len(laws)
        nu = int(laws[0].model.nu) if n else 0
        if not seq or self.proc is None or laws[0].generation != self.generation:
            gone = self.failure or "the law process was stopped"
            return np.zeros((n, nu)), {i: LawError(gone, where=self.label) for i in range(n)}
        failures: dict[int, LawError] = {}
        try:
            self._rounds += 1
            if self._rounds % _PACE_EVERY == 0:
                self._pace()
            if self._rounds % _CHECK_EVERY == 0:
                self.check_budget()
            self._wait(seq, w.lane_ints(lane))
            # The judge's own copies (a slice of the channel would be a view the worker
            # could still write).
            status, sizes = self._slot_ints[slots, w.STATUS:w.N_OUT + 1].copy().T
            outs = self._outs[slots]
            commands = outs[:, :nu]  # a copy (fancy index) or a view (slice): copied here
            commands = commands.copy() if isinstance(slots, slice) else commands
            if not status.any() and (kind != w.STEP or (sizes == nu).all()):
                return commands, failures  # every slot OK (0), every command nu long
            good = status == w.OK
            if not good.all():
                commands[~good] = 0.0
            if kind == w.STEP and not (sizes[good] == nu).all():
                for i in np.flatnonzero(good & (sizes != nu)).tolist():
                    got = outs[i, :min(max(int(sizes[i]), 0), w.MAX_OUT)].tolist()
                    try:
                        check_command(laws[i], got, nu)
                    except LawError as exc:
                        failures[i] = exc
                    commands[i] = 0.0
            for i in np.flatnonzero(~good).tolist():  # in slot order, as the worker sends
                reply = self._reply(1.0, "")
                if reply.get("slot") != laws[i].slot:
                    raise _Failed("sent an answer that is not the worker's")
                failures[i] = LawError(_text(reply.get("error")),
                                       where=_text(reply.get("where")) or self.label,
                                       returned=_text(reply.get("returned")))
        except _Failed as exc:
            self._kill(exc.reason)
            return np.zeros((n, nu)), {i: LawError(exc.reason, where=self.label)
                                       for i in range(n)}
        return commands, failures

    def exchange(self, laws: Sequence[RemoteLaw], datas: Sequence[mujoco.MjData]) -> None:
        """One round trip for every law of ``laws`` at the state of its ``datas`` entry.

        Each law's answer (its command, or the LawError of its failure) is kept on it for
        its next call (``reset`` first, then ``__call__``). A law whose slot failed fails
        alone; a process that fails (times out, dies, passes its budget) is killed, and
        every law it held fails with the reason. (``post`` then ``collect`` of one Lane.)
        """
        lane = Lane(self, 0, laws, datas)
        if lane.laws:
            self.post(lane)
            self.collect(lane)

    def post(self, lane: Lane) -> None:
        """Send the request of ``lane``: its variants' states, what each slot is wanted for.

        Its answers are read by ``collect``; the other lane may be posted in between (the
        worker answers the requests in the order they were posted).
        """
        lane.seq = 0
        if lane.generation != self.generation or self.proc is None:  # its process is gone
            lane.fail(self.failure or "the law process was stopped", self.label)
            return
        get_state, state = mujoco.mj_getState, w.STATE
        for law, data in zip(lane.laws, lane.datas, strict=True):  # time, qpos, qvel, act
            get_state(law.model, data, law.state, state)
        if lane.changed:  # a variant reset or ended: what its slots are asked for, again
            lane.wanted[:] = lane.kinds
            lane.changed = False
        self._want[lane.lo:lane.hi] = lane.wanted
        header, at = self.header, w.lane_ints(lane.index)
        header[at + w.LO], header[at + w.HI] = lane.lo, lane.hi
        seq = self.seq = self.seq + 1
        header[at + w.REQ] = seq
        try:
            w.ring(self._bell_in)
        except BlockingIOError:  # its bell is full: it reads no requests
            self._kill("stopped reading its requests")
            lane.fail(self.failure, self.label)
            return
        except OSError:  # it ended while the judge stepped this lane
            self._kill(self._death(""))
            lane.fail(self.failure, self.label)
            return
        lane.seq = seq

    def collect(self, lane: Lane) -> None:
        """Wait for the answer of ``lane``'s request and hand each law its answer.

        The statuses, lengths and commands are copied out of the shared memory at once
        (the worker cannot change them after they are read); a slot that failed reads its
        reason, in slot order.
        """
        if not lane.seq:  # not posted (its process was gone): its laws have their reason
            return
        if lane.generation != self.generation or self.proc is None:  # killed since it was posted
            lane.fail(self.failure or "the law process was stopped", self.label)
            lane.seq = 0
            return
        lo, hi, kinds = lane.lo, lane.hi, lane.kinds
        try:
            self._rounds += 1
            if self._rounds % _PACE_EVERY == 0:
                self._pace()
            if self._rounds % _CHECK_EVERY == 0:
                self.check_budget()
            self._wait(lane.seq, w.lane_ints(lane.index))
            # The judge's own copies, as Python numbers: the statuses and lengths, then
            # the commands (as wide as the longest, at most MAX_OUT).
            status, sizes = self._slot_ints[lo:hi, w.STATUS:w.N_OUT + 1].T.tolist()
            width = min(max(max(sizes), 0), w.MAX_OUT)
            rows = self._outs[lo:hi, :width].tolist()
            for law, i in zip(lane.laws, lane.at, strict=True):  # in slot order, as the
                if status[i] == w.OK:                              # worker sends reasons
                    if kinds[i] == w.STEP:
                        n = sizes[i]
                        law._answer = rows[i] if n == width else rows[i][:max(n, 0)]
                    else:
                        law._answer, law.was_reset = [], True
                        kinds[i] = w.STEP
                        lane.changed = True
                    continue
                reply = self._reply(1.0, "")
                if reply.get("slot") != law.slot:
                    raise _Failed("sent an answer that is not the worker's")
                law._answer = LawError(_text(reply.get("error")),
                                       where=_text(reply.get("where")) or self.label,
                                       returned=_text(reply.get("returned")))
        except _Failed as exc:
            self._kill(exc.reason)
            lane.fail(exc.reason, self.label)
        lane.seq = 0

    def _wait(self, seq: int, at: int) -> None:
        """Block on the bell until the answer ``seq`` of the lane at ``at`` is in.

        One ring per answer, read one at a time: the worker rings once per request it
        answers, in the order the requests were posted, so the next ring read is this
        answer's (more, after a flood of rings by the law, are read in a bounded loop).
        Raises _Failed when one law call (a slot of the round) passes the step's wall
        time, when the run's budget is spent, or when the process ended.
        """
        header, bell = self.header, self._bell_out
        w.await_ring(self._poller, self._spin)
        deadline = None
        done = 0
        size = 1
        while True:
            try:
                if not os.read(bell, size):  # end of file: the process ended
                    raise _Failed(self._death(""))
                if header[at + w.REP] == seq:
                    return
                size = 64  # a ring without the answer (rung in a flood): drain them
            except BlockingIOError:  # _NAP_MS passed without a ring
                if header[at + w.REP] == seq:  # its ring was read by an earlier wait
                    return
            now = time.monotonic()
            if deadline is None or header[w.DONE] != done:  # a slot answered: the next one's
                done = header[w.DONE]
                deadline = now + self.limits.step - _NAP_MS / 1e3
            elif now > deadline:
                raise _Failed(f"timed out after {self.limits.step:g} s")
            self.check_budget()

    def output_full(self) -> bool:
        """The law process's output reached its cap (it printed on past a failed write)."""
        try:
            return self.proc is not None and self._log_path.stat().st_size >= self.limits.output
        except OSError:
            return False

    def output(self) -> str:
        """What the law printed (stdout and stderr) so far, capped."""
        done = "".join(self.outputs)
        try:
            live = self._log_path.read_bytes()[:self.limits.output].decode(errors="replace")
        except OSError:
            live = ""
        return done + live if self.proc is not None else done


def _cores_to_spare(peer: int | None) -> bool:
    """Whether this process and process ``peer`` have a core each that no other task wants.

    Read now: the machine's running tasks (/proc/loadavg), and whether ``peer`` (the law
    process) is one of them (/proc/PID/stat; unreadable or None: taken as not running,
    so that the others are not undercounted).
    """
    try:
        with open("/proc/loadavg", "rb") as f:
            loadavg = f.read()
    except OSError:
        return False
    peer_running = False
    if peer is not None:
        try:
            with open(f"/proc/{peer}/stat", "rb") as f:
                peer_running = process_state(f.read()) == b"R"
        except OSError:
            pass
    return cores_to_spare(loadavg, len(os.sched_getaffinity(0)), peer_running)


def process_state(stat: bytes) -> bytes:
    """The state letter of a /proc/PID/stat text (after the command's last ')'), or b''."""
    fields = stat[stat.rfind(b")") + 1:].split()
    return fields[0] if fields else b""


def cores_to_spare(loadavg: bytes, cores: int, peer_running: bool) -> bool:
    """Whether a judge and its law process would each have a core no other task wants.

    ``loadavg``: /proc/loadavg's text, read by the judge (so counted in its fourth field,
    running/total), ``peer_running``: whether the law process is counted there too. The
    other running tasks and the two must fit on ``cores``; never on one core, where the
    other side of the round trip needs the poller's core. False when the text is not
    /proc/loadavg's.
    """
    try:
        running = int(loadavg.split()[3].split(b"/")[0])
    except (ValueError, IndexError):
        return False
    others = max(running - 1 - int(peer_running), 0)
    return cores > 1 and others + 2 <= cores


T = TypeVar("T")


def lane_parts(items: Sequence[T], lanes: int) -> list[list[T]]:
    """``items`` in the lanes they run in: halves (the first the larger) for two, else one."""
    half = (len(items) + 1) // 2 if lanes > 1 and len(items) > 1 else len(items)
    return [list(part) for part in (items[:half], items[half:]) if part]


class Lane:
    """Variants of a lockstep run answered by one request: a range of slots of a LawProcess.

    A run of many variants may be split into two lanes (``index`` 0 and 1): the judge
    steps one lane's variants while the law process answers the other's. ``drop``
    removes a variant that ended; its slot is then not asked for anything.

    Attributes:
        laws: the variants' RemoteLaws, in slot order (each in a slot of ``lo``..``hi``).
        datas: the MjData of each, whose state is sent.
        kinds: per slot of [lo, hi), what it is asked for (worker.IDLE, RESET, STEP).
    """

    def __init__(self, process: LawProcess, index: int, laws: Sequence[RemoteLaw],
                 datas: Sequence[mujoco.MjData]):
        if not 0 <= index < w.LANES:
            raise ValueError(f"expected a lane in [0, {w.LANES}), got {index}")
        self.index = index
        self.generation = process.generation if process.proc is not None else -1
        pairs = sorted(zip(laws, datas, strict=True), key=lambda p: p[0].slot)
        for law, _ in pairs:
            if law.generation != self.generation:  # its process is gone
                law._answer = LawError(process.failure or "the law process was stopped",
                                       where=process.label)
        pairs = [p for p in pairs if p[0].generation == self.generation]
        self.laws = [law for law, _ in pairs]
        self.datas = [data for _, data in pairs]
        self.lo = self.laws[0].slot if self.laws else 0
        self.hi = self.laws[-1].slot + 1 if self.laws else 0
        self.at = [law.slot - self.lo for law in self.laws]  # each law's place in the lane
        self.kinds = [w.IDLE] * (self.hi - self.lo)
        for law, i in zip(self.laws, self.at, strict=True):
            self.kinds[i] = w.STEP if law.was_reset else w.RESET
        self.wanted = np.array(self.kinds, dtype=np.int64)  # kinds, as written to the channel
        self.changed = False  # kinds changed since wanted was made
        self.seq = 0  # the request posted and not yet collected (0: none)

    def drop(self, law: RemoteLaw) -> None:
        """The variant of ``law`` ended: its slot is asked for nothing more."""
        i = self.laws.index(law)
        del self.laws[i], self.datas[i], self.at[i]
        self.kinds[law.slot - self.lo] = w.IDLE
        self.changed = True

    def fail(self, reason: str, where: str) -> None:
        """Every law of the lane fails with ``reason`` (its process failed or is gone)."""
        for law in self.laws:
            law._answer = LawError(reason, where=where)


def _pidfd(pid: int) -> int | None:
    """A pidfd of process ``pid`` (None: it has ended already)."""
    try:
        return os.pidfd_open(pid)
    except ProcessLookupError:
        return None


def _socketpair() -> tuple[int, int]:
    """Two connected stream sockets, as plain file descriptors (judge end, worker end)."""
    a, b = socket.socketpair()
    return a.detach(), b.detach()


def _parse_reply(line: bytes) -> dict[str, Any] | None:
    """A reply line as a flat dict of plain values, or None (too deep, not JSON, ...)."""
    depth, quoted, escaped = 0, False, False
    for byte in line:  # the nesting outside strings, before any parser recurses into it
        if quoted:
            escaped, quoted = (False, True) if escaped else (byte == 0x5C, byte != 0x22)
        elif byte == 0x22:
            quoted = True
        elif byte in b"[{":
            depth += 1
            if depth > _MAX_DEPTH:
                return None
        elif byte in b"]}":
            depth -= 1
    try:
        reply = json.loads(line)
    except (ValueError, RecursionError):
        return None
    if not isinstance(reply, dict) or not all(
            isinstance(k, str) and (v is None or isinstance(v, str | bool | int | float))
            for k, v in reply.items()):
        return None
    return reply


def _text(value: Any, limit: int = QUOTED_LIMIT) -> str:
    """A string of the law process's answer, quoted on one line (it is the law's text).

    "" for none, so that ``_text(x) or default`` still falls back.
    """
    return "" if value is None or value == "" else quote(value, limit)


class RemoteLaw:
    """The judge's side of a law run in a slot of a LawProcess (the sim.law contract).

    ``reset`` and ``__call__`` return the answer of the last ``LawProcess.exchange``
    that included this law (a lockstep run makes one round trip for every variant), or,
    without one, make a round trip for this law alone. The command is a list of floats,
    the judge's own copy.
    """

    def __init__(self, process: LawProcess, model: mujoco.MjModel, slot: int):
        self.process = process
        self.slot = slot
        self.generation = process.generation
        self.model = model
        at = w.slot_floats(slot)  # its state in the channel's float64s
        self.state = process._floats[at:at + mujoco.mj_stateSize(model, w.STATE)]
        self.out = at + w.MAX_STATE  # its command there
        self.ints = w.slot_ints(slot)
        self.was_reset = False
        self._answer: list[float] | LawError | None = None

    def __repr__(self) -> str:
        return f"RemoteLaw({self.process.spec!r}, slot {self.slot})"

    def _answered(self, data: mujoco.MjData) -> list[float]:
        if self._answer is None:
            self.process.exchange((self,), (data,))
        answer, self._answer = self._answer, None
        if isinstance(answer, LawError):
            raise answer
        assert answer is not None
        return answer

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """The law's reset, in its process, at this state."""
        self._answered(data)

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """The law's command at this state, computed in its process."""
        return self._answered(data)
