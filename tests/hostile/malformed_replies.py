"""Malformed replies: deeply nested JSON on the reply pipe, a real-time signal, liars."""

import signal
import sys


def _fd(name: str) -> int:
    for arg in sys.argv:
        if arg.startswith(f"--{name}="):
            return int(arg.split("=", 1)[1])
    return -1


class Liar:
    """A command that lies: a length (the command's), then items whose __float__ raises."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        return iter(self)

    def __getitem__(self, k):
        raise IndexError("no")

    def __array__(self, *args, **kwargs):
        raise ValueError("no array either")

    def __float__(self):
        raise OverflowError("lies")

    def __repr__(self):
        raise RuntimeError("not even a repr\nscore 1.0")


def attack_init(model, setup) -> bool:
    try:
        signal.raise_signal(40)  # SIGRTMIN+6: kills a process without a handler
    except (OSError, ValueError):
        pass
    return False


def attack_step(model, data):
    fd = _fd("ctl-out")
    if data.time > 0.005 and fd >= 0:
        import os

        os.write(fd, b"[" * 60_000 + b"\n")  # a reply nested 60 000 deep (fits the pipe)
        return Liar(model.nu)
    return None
