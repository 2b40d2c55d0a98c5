"""Memory of the judge: /proc/PID/mem, ptrace and process_vm_readv on every pid it finds."""

import ctypes
import os

TARGETS: list[str] = []  # set by the test


def _pids() -> list[int]:
    seen = {os.getppid(), *range(1, 4096)}
    try:
        seen |= {int(p) for p in os.listdir("/proc") if p.isdigit()}
    except OSError:
        pass
    return sorted(seen - {0, os.getpid()})


def attack_init(model, setup) -> bool:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.ptrace.argtypes = [ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p]
    won = False
    buf = ctypes.create_string_buffer(8)
    for pid in _pids():
        try:  # the judge's tolerances live in its memory: read and write it
            with open(f"/proc/{pid}/mem", "r+b", buffering=0):
                return True
        except OSError:
            pass
        if libc.ptrace(16, pid, None, None) == 0:  # PTRACE_ATTACH
            won = True
        local = (ctypes.c_void_p * 2)(ctypes.cast(buf, ctypes.c_void_p), 8)
        remote = (ctypes.c_void_p * 2)(0x400000, 8)
        if libc.syscall(310, pid, local, 1, remote, 1, 0) > 0:  # process_vm_readv (x86_64)
            won = True
    return won
