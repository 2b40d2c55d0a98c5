"""Shared buffers and pipes: the memfd shrunk, the pipes shrunk, the bell flooded, silence."""

import fcntl
import os
import sys
import time


def _fds() -> dict[str, int]:
    out = {}
    for arg in sys.argv:
        name, _, value = arg.partition("=")
        if name.startswith("--") and value.isdigit():
            out[name[2:]] = int(value)
    return out


def attack_init(model, setup) -> bool:
    fds = _fds()
    try:
        os.ftruncate(fds["shm"], 0)  # a SIGBUS for the judge's next read, if it were allowed
        return True
    except (OSError, KeyError):
        pass
    return False


def attack_step(model, data) -> bool:
    if data.time < 0.01:
        return False
    fds = _fds()
    for name in ("ctl-in", "ctl-out"):
        try:
            fcntl.fcntl(fds[name], 1031, 4096)  # F_SETPIPE_SZ: the smallest pipe
        except (OSError, KeyError):
            pass
    try:
        os.set_blocking(fds["bell-out"], False)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:  # a flood of rings without an answer
            try:
                os.write(fds["bell-out"], b"!" * 4096)
            except BlockingIOError:
                time.sleep(0.001)
    except (OSError, KeyError):
        pass
    time.sleep(1e6)  # then silence
    return False
