"""The law process's sandbox: run as a script, it starts the worker cut off from the judge.

``python -I -S sandbox.py CONFIG`` (standard library only, CONFIG one JSON argument) is
started by the judge (sim.grading.remote) as root or as any user. It:

1. asks the kernel to kill it when the judge dies (PR_SET_PDEATHSIG);
2. unshares new mount, PID, network, IPC and UTS namespaces (and, when not root or when
   CONFIG asks for ``user_namespace``, a user namespace first, the judge's uid mapped to
   the namespace's root);
3. forks: the child is process 1 of the new PID namespace, so that when it ends the
   kernel kills every process left in it; this process waits for it, writes its wait
   status to the status pipe, and ends the same way (the same exit status or signal);
4. in the child: a new root on a small tmpfs, holding read-only binds of the system
   (/usr, the loader), Python's prefix, one folder per allowed package (numpy, mujoco)
   under /site, the law's folder at /law and the worker at /grader/worker.py, nothing
   else of the machine; /tmp a tmpfs capped in bytes and files (/dev/shm is a link to
   it), /proc of the new PID namespace, /dev with null, zero, random and urandom; the old
   root detached (pivot_root);
5. drops to the unprivileged uid and gid of CONFIG when root (no groups, every
   capability gone; in a user namespace, the capabilities are cleared), sets
   no_new_privs, the parent-death signal again (a uid change clears it), the resource
   limits, and runs the worker (which installs its system-call allowlist before it
   loads the law).

A failure of any step prints one line ``sandbox: WHAT: WHY`` on stderr and ends with
status ``FAILED`` (70), so the judge can refuse with that line.
"""

from __future__ import annotations

import ctypes
import json
import os
import platform
import signal
import struct
import sys

FAILED = 70  # exit status of a sandbox that could not be made (the judge refuses)

CLONE_NEWNS, CLONE_NEWUTS, CLONE_NEWIPC = 0x00020000, 0x04000000, 0x08000000
CLONE_NEWUSER, CLONE_NEWPID, CLONE_NEWNET = 0x10000000, 0x20000000, 0x40000000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC = 1, 2, 4, 8
MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = 32, 4096, 16384, 1 << 18
_KEEP_FLAGS = MS_NOEXEC | 1024 | 2048 | 4096  # noexec, noatime, nodiratime, relatime
MNT_DETACH = 2
PR_SET_PDEATHSIG, PR_SET_NO_NEW_PRIVS, PR_SET_DUMPABLE = 1, 38, 4
_PIVOT_ROOT = {"x86_64": 155, "aarch64": 41}
_DEVICES = ("null", "zero", "random", "urandom")

_libc = ctypes.CDLL(None, use_errno=True)


class SandboxFailed(Exception):
    """One step of the sandbox failed: what, and the system's reason."""


def _check(result: int, what: str) -> None:
    if result != 0:
        err = ctypes.get_errno()
        raise SandboxFailed(f"{what}: {os.strerror(err)} (errno {err})")


def _prctl(option: int, value: int, what: str) -> None:
    _libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong,
                            ctypes.c_ulong]
    _check(_libc.prctl(option, value, 0, 0, 0), what)


def _mount(source: str | None, target: str, fstype: str | None, flags: int,
           options: str | None = None) -> None:
    _libc.mount.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_ulong,
                            ctypes.c_char_p]
    def enc(text: str | None) -> bytes | None:
        return None if text is None else text.encode()

    _check(_libc.mount(enc(source), enc(target), enc(fstype), flags, enc(options)),
           f"mount {fstype or source} on {target}")


def _bind(source: str, target: str) -> None:
    """A read-only bind of ``source`` at ``target`` (created, a folder or a file)."""
    if os.path.isdir(source):
        os.makedirs(target, exist_ok=True)
    else:
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with open(target, "w"):
            pass
    _mount(source, target, None, MS_BIND | MS_REC)
    kept = os.statvfs(source).f_flag & _KEEP_FLAGS  # locked flags must be kept (user ns)
    _mount(None, target, None, MS_BIND | MS_REMOUNT | MS_RDONLY | MS_NOSUID | MS_NODEV | kept)


def _write(path: str, text: str) -> None:
    fd = os.open(path, os.O_WRONLY)
    try:
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def _drop_capabilities() -> None:
    """Clear the effective, permitted and inheritable capability sets (capset)."""
    header = struct.pack("Ii", 0x20080522, 0)  # _LINUX_CAPABILITY_VERSION_3, this thread
    data = bytes(24)  # two {effective, permitted, inheritable} u32 triples, all zero
    _check(_libc.capset(ctypes.c_char_p(header), ctypes.c_char_p(data)), "capset")


def _make_root(cfg: dict, root: str) -> None:
    """The child's new root at ``root`` (a folder of the judge), then pivot into it."""
    _mount(None, "/", None, MS_REC | MS_PRIVATE)
    _mount("tmpfs", root, "tmpfs", MS_NOSUID | MS_NODEV, "size=1m,nr_inodes=1024,mode=0755")
    for top in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.islink(top):  # merged /usr: /lib64 -> usr/lib64 (the loader's path)
            os.symlink(os.readlink(top), root + top)
    for source, target in cfg["binds"]:
        _bind(source, root + target)
    tmp = root + "/tmp"
    os.makedirs(tmp, exist_ok=True)
    _mount("tmpfs", tmp, "tmpfs", MS_NOSUID | MS_NODEV,
           f"size={int(cfg['tmp_bytes'])},nr_inodes={int(cfg['tmp_files'])},mode=1777")
    os.makedirs(root + "/dev", exist_ok=True)
    for name in _DEVICES:
        if os.path.exists(f"/dev/{name}"):
            target = f"{root}/dev/{name}"
            with open(target, "w"):
                pass
            _mount(f"/dev/{name}", target, None, MS_BIND)
    os.symlink("/tmp", root + "/dev/shm")
    os.makedirs(root + "/proc", exist_ok=True)
    _mount("proc", root + "/proc", "proc", MS_NOSUID | MS_NODEV | MS_NOEXEC)
    os.chdir(root)
    nr = _PIVOT_ROOT.get(platform.machine())
    if nr is None:
        raise SandboxFailed(f"pivot_root: unknown architecture {platform.machine()}")
    _check(_libc.syscall(nr, b".", b"."), "pivot_root")
    _libc.umount2.argtypes = [ctypes.c_char_p, ctypes.c_int]
    _check(_libc.umount2(b".", MNT_DETACH), "detach the old root")
    os.chdir("/")
    _mount(None, "/", None, MS_REMOUNT | MS_BIND | MS_RDONLY | MS_NOSUID | MS_NODEV)


def _child(cfg: dict) -> None:
    """Process 1 of the new PID namespace: the root, the uid, the limits; run the worker."""
    import resource

    os.setsid()  # its own session: kill(0, ...) reaches nothing outside
    _make_root(cfg, cfg["root"])
    if cfg["as_root"]:
        uid = int(cfg["uid"])
        _check(_libc.setgroups(0, None), "setgroups")
        _check(_libc.setresgid(uid, uid, uid), f"setresgid {uid}")
        _check(_libc.setresuid(uid, uid, uid), f"setresuid {uid}")
    _drop_capabilities()
    _prctl(PR_SET_NO_NEW_PRIVS, 1, "no_new_privs")
    _prctl(PR_SET_PDEATHSIG, signal.SIGKILL, "parent-death signal")
    for name, value in cfg["rlimits"].items():
        limit = int(value)
        resource.setrlimit(getattr(resource, name), (limit, limit))
    os.chdir("/tmp")
    argv = cfg["argv"]
    os.execve(argv[0], argv, cfg["env"])


def main(argv: list[str]) -> None:
    """Unshare, fork the namespace's first process, wait for it, end as it ended."""
    cfg = json.loads(argv[1])
    status_fd = int(cfg["status_fd"])
    try:
        _prctl(PR_SET_PDEATHSIG, signal.SIGKILL, "parent-death signal")
        if os.getppid() != int(cfg["judge"]):  # the judge died before the line above
            os._exit(FAILED)
        as_root = os.geteuid() == 0 and not cfg.get("user_namespace")
        cfg["as_root"] = as_root
        cfg["uid"] = int(cfg["uid_base"]) + os.getpid()  # unique while this process lives
        if as_root:  # the uid is this process's alone: its process limit counts threads
            cfg["rlimits"]["RLIMIT_NPROC"] = int(cfg["threads"])
        flags = CLONE_NEWNS | CLONE_NEWPID | CLONE_NEWNET | CLONE_NEWIPC | CLONE_NEWUTS
        uid, gid = os.geteuid(), os.getegid()
        _check(_libc.unshare(flags if as_root else flags | CLONE_NEWUSER),
               "unshare (mount, PID, network namespaces" + ("" if as_root else
                                                            ", user namespace") + ")")
        if not as_root:
            _write("/proc/self/setgroups", "deny")
            _write("/proc/self/uid_map", f"0 {uid} 1")
            _write("/proc/self/gid_map", f"0 {gid} 1")
    except (SandboxFailed, OSError) as exc:
        print(f"sandbox: {exc}", file=sys.stderr, flush=True)
        os._exit(FAILED)
    pid = os.fork()
    if pid == 0:
        try:
            os.close(status_fd)
            _child(cfg)
        except BaseException as exc:  # noqa: BLE001 (any failure: one line, a distinct status)
            print(f"sandbox: {exc}", file=sys.stderr, flush=True)
        os._exit(FAILED)
    # The judge's descriptors are the child's alone: the judge sees their end when it ends.
    for fd in cfg["fds"]:
        os.close(int(fd))
    os.write(status_fd, struct.pack("<q", pid))
    while True:
        try:
            _, status = os.waitpid(pid, 0)
            break
        except InterruptedError:
            continue
    os.write(status_fd, struct.pack("<q", status))
    os.close(status_fd)
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:
            signal.signal(sig, signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, [sig])
        except (OSError, ValueError):  # SIGKILL has no handler to reset
            pass
        os.kill(os.getpid(), sig)
        os._exit(128 + sig)
    os._exit(os.WEXITSTATUS(status) if os.WIFEXITED(status) else FAILED)


if __name__ == "__main__":
    main(sys.argv)
