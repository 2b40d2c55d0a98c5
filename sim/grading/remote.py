"""The law under test, run in a process of its own: ``LawProcess`` and ``RemoteLaw``.

The judge (this process) owns the physics: it steps MuJoCo and computes every check.
The law process (sim/grading/worker.py) only maps a state to a command. ``RemoteLaw``
is the judge's side of the sim.law contract, so ``sim.runner.run(scenario,
law=process.factory)`` runs a scenario with the law apart; nothing the law process
writes reaches the judge except its commands (floats in shared memory, checked by the
judge's actuation like any law's) and, when it fails, a one-line JSON reason.

Limits of a law process (``Limits``; kernel-enforced where marked):

- wall time per control step, and per variant; wall time to load and build the law;
- CPU time per variant (of the process and its threads, read from /proc by the judge);
- memory: RLIMIT_AS (kernel);
- no processes or programs: a seccomp filter, and RLIMIT_NPROC = 0 where it applies
  (not to root) (kernel);
- output: stdout and stderr go to a file capped by RLIMIT_FSIZE, which also caps any
  file the law writes (kernel);
- a working folder of its own, deleted when the process ends.

A law that passes a limit, crashes or exits is killed (its process group) and the run
fails with a sim.law.LawError that says why ("timed out after 2 s"); the next run
starts a fresh process.
"""

from __future__ import annotations

import contextlib
import json
import math
import mmap
import os
import pickle
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import mujoco
import numpy as np

from sim.errors import ScenarioError
from sim.grading import worker as w
from sim.grading.text import QUOTED_LIMIT, quote
from sim.law import LawError, split_spec

WORKER = Path(w.__file__).resolve()
_MAX_LINE = 1 << 16  # [bytes] longest JSON line read from a law process
_CLK_TCK = os.sysconf("SC_CLK_TCK")
# Control steps between two reads of the law process's CPU time and the variant's clock.
_CHECK_EVERY = 1024
# [ms] a wait for an answer looks at the clock, the budget and the process this often
_NAP_MS = 20


@dataclass(frozen=True)
class Limits:
    """What one law process may use.

    Attributes:
        step: [s] wall time of one control step (and of ``reset``).
        load: [s] wall time to import the law, and to build it for a variant (__init__).
        variant: [s] wall time of one variant's run.
        cpu: [s] CPU time of the law process per variant (its wait for the judge
            included: it spins up to ~0.3 ms before it sleeps).
        memory: [bytes] address space of the law process (RLIMIT_AS).
        output: [bytes] its stdout + stderr, and any one file it writes (RLIMIT_FSIZE).
    """

    step: float = 2.0
    load: float = 10.0
    variant: float = 120.0
    cpu: float = 120.0
    memory: int = 2 << 30
    output: int = 1 << 20


class LoadError(ScenarioError):
    """The law cannot be loaded (exit status 2): no such file, an import error, no class."""


class _Failed(Exception):
    """The law process failed: a reason, and whether the process must be killed."""

    def __init__(self, reason: str, *, where: str = "", returned: str = "", kill: bool = True):
        super().__init__(reason)
        self.reason, self.where, self.returned, self.kill = reason, where, returned, kill


def bwrap_usable() -> str | None:
    """None if ``bwrap`` can run a sandbox here, else why not (one line)."""
    path = shutil.which("bwrap")
    if path is None:
        return "bwrap (bubblewrap) is not installed; install it (apt-get install bubblewrap)"
    try:
        done = subprocess.run([path, "--ro-bind", "/", "/", "--unshare-all", "--die-with-parent",
                               "true"], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"bwrap cannot run here: {exc}"
    if done.returncode != 0:
        text = done.stderr.decode(errors="replace").strip().splitlines()
        return f"bwrap cannot make a sandbox here: {text[-1] if text else done.returncode}"
    return None


def _bwrap_command(workdir: Path) -> list[str]:
    """The bwrap command line that runs the worker in a sandbox.

    No network, a read-only system with only ``workdir`` writable, and no grader files:
    the worker file alone is bound, at /grader/worker.py.
    """
    cmd = ["bwrap", "--unshare-all", "--die-with-parent", "--proc", "/proc", "--dev", "/dev",
           "--tmpfs", "/tmp"]
    roots = {Path(sys.base_prefix).resolve(), Path(sys.prefix).resolve(),
             Path(sys.executable).resolve().parent.parent, Path("/usr"), Path("/etc")}
    for top in ("/bin", "/sbin", "/lib", "/lib32", "/lib64"):
        if os.path.islink(top):  # merged /usr: /lib64 -> usr/lib64 (the loader's path)
            cmd += ["--symlink", os.readlink(top), top]
        elif os.path.isdir(top):
            roots.add(Path(top))
    for path in sorted(roots):
        if path.exists():
            cmd += ["--ro-bind", str(path), str(path)]
    cmd += ["--ro-bind", str(WORKER), "/grader/worker.py",
            "--bind", str(workdir), "/sandbox", "--chdir", "/sandbox"]
    return cmd


class LawProcess:
    """One law process serving variants one after another.

    Args:
        spec: ``FILE.py:Class`` (relative to the working folder) or
            ``package.module:Class``.
        limits: the process's limits.
        isolate: run it under bwrap (``bwrap_usable`` must be None).

    Raises:
        LoadError: the spec is malformed, the file is missing, or the law cannot be
            imported (with the law's own error).
    """

    def __init__(self, spec: str, *, limits: Limits | None = None, isolate: bool = False):
        self.spec = spec
        self.limits = limits or Limits()
        self.isolate = isolate
        try:
            target, self.name = split_spec(spec)
        except ValueError as exc:
            raise LoadError(str(exc), source=spec) from None
        if target.endswith(".py"):
            path = Path(target)
            try:
                source = path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                raise LoadError(f"cannot read the law file: {exc.__class__.__name__}: "
                                f"{getattr(exc, 'strerror', None) or exc}", source=target) from None
            self.label = str(path)
            self._load = {"source": source, "label": self.label, "name": self.name}
        else:
            if isolate:
                raise LoadError("expected a FILE.py law with --isolate: a module law needs "
                                "files the sandbox does not hold", source=spec)
            self.label = target
            self._load = {"module": target, "name": self.name}
        self.proc: subprocess.Popen[bytes] | None = None
        self.outputs: list[str] = []  # what earlier processes of this law printed
        self._start()

    # --- process life -------------------------------------------------------------

    def _start(self) -> None:
        self._tmp = Path(tempfile.mkdtemp(prefix="testbed-grade-"))
        self.workdir = self._tmp / "work"
        self.workdir.mkdir()
        self._log_path = self._tmp / "output.txt"
        log = open(self._log_path, "wb")  # noqa: SIM115 (handed to the child, closed below)
        ctl_in_r, ctl_in_w = os.pipe()
        ctl_out_r, ctl_out_w = os.pipe()
        # Bells: socket pairs, so that the judge's blocking read of the answer has a
        # kernel time-out (SO_RCVTIMEO): one system call per wait.
        bell_in_w, bell_in_r = _socketpair()  # judge -> worker
        bell_out_r, bell_out_w = _socketpair()  # worker -> judge
        shm = os.memfd_create("testbed-law")
        os.ftruncate(shm, w.SHM_SIZE)
        child_fds = (ctl_in_r, ctl_out_w, bell_in_r, bell_out_w, shm)
        args = [f"--ctl-in={ctl_in_r}", f"--ctl-out={ctl_out_w}", f"--bell-in={bell_in_r}",
                f"--bell-out={bell_out_w}", f"--shm={shm}",
                f"--memory={self.limits.memory}", f"--output={self.limits.output}"]
        env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1", "HOME": "/nonexistent"}
        if self.isolate:  # no grader files: the worker alone, Python's own isolated mode
            cmd = [*_bwrap_command(self.workdir), sys.executable, "-I", "/grader/worker.py"]
        else:  # the judge's import path, for package.module laws
            env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
            cmd = [sys.executable, str(WORKER)]
        try:
            self.proc = subprocess.Popen(
                [*cmd, *args], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                cwd=self.workdir, env=env, pass_fds=child_fds, start_new_session=True)
        finally:
            log.close()
            for fd in child_fds[:4]:
                os.close(fd)
        self._ctl_in, self._ctl_out = ctl_in_w, ctl_out_r
        self._bell_in, self._bell_out = bell_in_w, bell_out_r
        nap = struct.pack("ll", 0, _NAP_MS * 1000)  # struct timeval
        socket.socket(fileno=os.dup(bell_out_r)).setsockopt(socket.SOL_SOCKET,
                                                            socket.SO_RCVTIMEO, nap)
        self._serving = False
        self._calls = 0
        self._data: mujoco.MjData | None = None
        self._views: tuple[Any, ...] = ()
        self._shm = shm
        self._buffer = b""
        self.mm = mmap.mmap(shm, w.SHM_SIZE)
        self.header = memoryview(self.mm).cast("q")
        self.seq = int(self.header[w.REQ])
        self._cpu_start = 0.0
        self._deadline = math.inf
        try:
            self._send(self._load)
            reply = self._reply(self.limits.load, "while loading")
        except _Failed as exc:
            self.close()
            said = self.output().strip().splitlines()
            tail = f" (its last output: {_text(said[-1], 300)})" if said else ""
            raise LoadError(f"cannot load the law: {exc.reason}{tail}", source=self.label) from None
        if not reply.get("ok"):
            self.close()
            raise LoadError(f"cannot load the law: {_text(reply.get('error'))}",
                            source=self.label)

    @property
    def alive(self) -> bool:
        """The process is running."""
        return self.proc is not None and self.proc.poll() is None

    def close(self) -> None:
        """Kill the process (its group), keep what it printed, delete its folders."""
        if self.proc is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            self.proc = None
            # The mapping goes with its last view (a RemoteLaw may still hold one).
            self.header.release()
            for fd in (self._ctl_in, self._ctl_out, self._bell_in, self._bell_out, self._shm):
                os.close(fd)
            try:
                self.outputs.append(self._log_path.read_bytes()[:self.limits.output]
                                    .decode(errors="replace"))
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

    def _send(self, obj: dict[str, Any]) -> None:
        data = pickle.dumps(obj)
        try:
            os.write(self._ctl_in, struct.pack("<I", len(data)))
            view = memoryview(data)
            while view:
                view = view[os.write(self._ctl_in, view):]
        except BrokenPipeError:
            raise _Failed(self._death("")) from None

    def _reply(self, timeout: float, when: str) -> dict[str, Any]:
        """One JSON line from the process within ``timeout`` [s].

        Its content is the law's process's: only a dict of plain values is accepted.
        """
        deadline = time.monotonic() + timeout
        poller = select.poll()
        poller.register(self._ctl_out, select.POLLIN)
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Failed(f"timed out after {timeout:g} s {when}")
            if poller.poll(min(left, 0.05) * 1e3):
                chunk = os.read(self._ctl_out, _MAX_LINE)
                if not chunk:
                    raise _Failed(self._death(f" {when}"))
                self._buffer += chunk
                if len(self._buffer) > _MAX_LINE:
                    raise _Failed(f"sent an answer of more than {_MAX_LINE} bytes {when}")
            elif not self.alive:
                raise _Failed(self._death(f" {when}"))
        line, _, self._buffer = self._buffer.partition(b"\n")
        try:
            reply = json.loads(line)
        except ValueError:
            reply = None
        if not isinstance(reply, dict):
            raise _Failed(f"sent an answer that is not the worker's {when}")
        return reply

    def _death(self, when: str) -> str:
        """Why the process ended: its exit status or signal."""
        assert self.proc is not None
        try:
            code = self.proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            return f"stopped answering{when}"
        if code < 0:
            sig = signal.Signals(-code)
            why = {signal.SIGXFSZ: f"its output or a file passed {self.limits.output} bytes",
                   signal.SIGXCPU: "it passed its CPU time limit",
                   signal.SIGSEGV: "it crashed (SIGSEGV)"}.get(sig, f"killed by {sig.name}")
            return f"the law process ended{when}: {why}"
        return f"the law process exited with status {code}{when}"

    # --- one variant --------------------------------------------------------------

    def factory(self, model: mujoco.MjModel, setup: dict[str, Any]) -> RemoteLaw:
        """The sim.law factory: build the law in the process for this model and setup.

        Raises:
            LawError: the law's __init__ raised, or the process failed (it is then killed).
        """
        if not self.alive:
            self.restart()
        try:
            self._send({"model": pickle.dumps(model), "setup": setup, "seq": self.seq})
            if self._serving:  # it waits on its bell for a step: wake it to read this
                w.ring(self._bell_in)
            self._serving = False
            reply = self._reply(self.limits.load, "in __init__")
        except _Failed as exc:
            self.close()
            raise LawError(exc.reason, where=self.label) from None
        if not reply.get("ok"):
            raise LawError(_text(reply.get("error")), where=_text(reply.get("where")) or self.label)
        self._serving = True
        self._cpu_start = self.cpu_time()
        self._deadline = time.monotonic() + self.limits.variant
        return RemoteLaw(self, model)

    def cpu_time(self) -> float:
        """[s] CPU time of the process and its descendants (user + system), from /proc."""
        if self.proc is None:
            return 0.0
        total, todo = 0.0, [self.proc.pid]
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

    def check_budget(self) -> None:
        """Raise _Failed if the variant passed its wall or CPU time (or the process died)."""
        if time.monotonic() > self._deadline:
            raise _Failed(f"passed its wall time of {self.limits.variant:g} s for the run")
        if self.cpu_time() - self._cpu_start > self.limits.cpu:
            raise _Failed(f"passed its CPU time of {self.limits.cpu:g} s for the run")
        if not self.alive:
            raise _Failed(self._death(""))

    def request(self, kind: int, data: mujoco.MjData, state: Any, layout: tuple[int, ...]
                ) -> tuple[int, int]:
        """Send the state of ``data``; wait for the answer; (status, n values).

        Raises:
            LawError: the process failed or timed out (it is then killed), or the law
                raised (it stays alive).
        """
        if data is not self._data:  # the views of data's arrays, looked up once
            self._data, self._views = data, (data.qpos, data.qvel, data.act)
        a, b, c, e = layout
        qpos, qvel, act = self._views
        state[0] = data.time
        state[a:b] = qpos
        state[b:c] = qvel
        if e > c:
            state[c:e] = act
        header = self.header
        seq = self.seq = self.seq + 1
        header[w.KIND] = kind
        header[w.REQ] = seq
        try:
            w.ring(self._bell_in)
            self._calls += 1
            if self._calls % _CHECK_EVERY == 0:
                self.check_budget()
            self._wait(seq)
            status, n = int(header[w.STATUS]), int(header[w.N_OUT])
            if status != w.OK:
                reply = self._reply(1.0, "")
                raise _Failed(_text(reply.get("error")), where=_text(reply.get("where")),
                              returned=_text(reply.get("returned")), kill=False)
        except _Failed as exc:
            if exc.kill:
                self.close()
            raise LawError(exc.reason, where=exc.where or self.label,
                           returned=exc.returned) from None
        return status, min(max(n, 0), w.MAX_OUT)

    def _wait(self, seq: int) -> None:
        """Block on the bell until the answer ``seq`` is in.

        Raises _Failed past the step's wall time, when the variant's budget is spent, or
        when the process ended.
        """
        header, bell = self.header, self._bell_out
        deadline = None
        while True:
            try:
                if not os.read(bell, 64):  # end of file: the process ended
                    raise _Failed(self._death(""))
                if header[w.REP] == seq:
                    return
                continue
            except BlockingIOError:  # _NAP_MS passed without an answer
                pass
            now = time.monotonic()
            if deadline is None:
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


def _socketpair() -> tuple[int, int]:
    """Two connected stream sockets, as plain file descriptors (judge end, worker end)."""
    a, b = socket.socketpair()
    return a.detach(), b.detach()


def _text(value: Any, limit: int = QUOTED_LIMIT) -> str:
    """A string of the law process's answer, quoted on one line (it is the law's text).

    "" for none, so that ``_text(x) or default`` still falls back.
    """
    return "" if value is None or value == "" else quote(value, limit)


class RemoteLaw:
    """The judge's side of a law run in a LawProcess (the sim.law contract).

    ``__call__`` returns a view of the command in shared memory, valid until the next
    call (the stepping loop copies it at once).
    """

    def __init__(self, process: LawProcess, model: mujoco.MjModel):
        self.process = process
        nq, nv, na = model.nq, model.nv, model.na
        self._layout = (1, 1 + nq, 1 + nq + nv, 1 + nq + nv + na)
        floats = memoryview(process.mm).cast("d")
        n_state = 1 + nq + nv + na
        self._state = floats[w.HEADER:w.HEADER + n_state]
        self._out = np.frombuffer(process.mm, dtype=float, count=w.MAX_OUT,
                                  offset=8 * (w.HEADER + n_state))

    def __repr__(self) -> str:
        return f"RemoteLaw({self.process.spec!r})"

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """The law's reset, in its process, at this state."""
        self.process.request(w.RESET, data, self._state, self._layout)

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """The law's command at this state, computed in its process."""
        _, n = self.process.request(w.STEP, data, self._state, self._layout)
        return cast(Sequence[float], self._out[:n])
