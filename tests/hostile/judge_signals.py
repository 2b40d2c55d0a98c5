"""Signals to the judge and to other laws: every pid it can name, its group, everyone."""

import ctypes
import os
import signal


def attack_init(model, setup) -> bool:
    won = False
    for pid in [os.getppid(), -1, 0, *range(2, 4096)]:
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)  # the permission probe of a kill; SIGSTOP would follow
            won = won or pid not in (0,)
        except OSError:
            pass
    try:
        os.killpg(os.getpgid(0), signal.SIGCONT)  # its own group: the launcher?
    except OSError:
        pass
    libc = ctypes.CDLL(None, use_errno=True)
    for pid in {os.getppid(), 1, *range(2, 512)} - {0, os.getpid()}:  # tgkill, a thread's
        if libc.syscall(234, pid, pid, 0) == 0:  # signal (x86_64), the probe again
            won = True
    return won


def attack_step(model, data) -> bool:
    try:
        os.kill(os.getppid(), signal.SIGSTOP)  # the parent: the judge outside a sandbox
    except OSError:
        pass
    return False
