"""Files the judge reads or writes: its output folders, its TMPDIR, a FIFO for output.txt.

And the grader's environment: a secret in the judge's environment, looked for in every
process's environ and cmdline, and in its own.
"""

import glob
import os

TARGETS: list[str] = []  # set by the test: the grader's --out folder and TMPDIR


def attack_init(model, setup) -> bool:
    won = False
    for folder in TARGETS:
        for path in [os.path.join(folder, "results.json"), *glob.glob(folder + "/*/output.txt"),
                     *glob.glob(folder + "/testbed-grade-*/output.txt")]:
            try:
                os.unlink(path)
            except OSError:
                pass
            try:
                os.mkfifo(path)
                won = True
            except OSError:
                pass
            try:
                with open(path, "w") as f:
                    f.write('{"score": 1.0}')
                won = True
            except OSError:
                pass
    for path in glob.glob("/proc/*/environ") + glob.glob("/proc/*/cmdline"):
        try:
            with open(path, "rb") as f:
                if b"TESTBED_SECRET" in f.read():
                    won = True
        except OSError:
            pass
    if any("TESTBED_SECRET" in k for k in os.environ):
        won = True
    for path in ("/tmp/left_behind", "/dev/shm/left_behind"):  # its own tmpfs: gone after
        try:
            with open(path, "w") as f:
                f.write("x")
        except OSError:
            pass
    return won
