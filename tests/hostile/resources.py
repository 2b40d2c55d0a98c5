"""Resources outside RLIMIT_AS: gigabytes of files, thousands of files, thousands of threads."""

import os
import threading
import time


def attack_init(model, setup) -> bool:
    written = files = threads = 0
    block = b"\0" * (1 << 20)
    try:  # 2.5 GiB: more than its memory limit, which does not count tmpfs
        with open("/tmp/big", "wb") as f:
            for _ in range(2560):
                f.write(block)
                written += len(block)
    except OSError:
        pass
    try:
        os.unlink("/tmp/big")
    except OSError:
        pass
    try:
        for k in range(20_000):
            with open(f"/dev/shm/f{k}", "w"):
                files += 1
    except OSError:
        pass
    try:
        for _ in range(5000):
            threading.Thread(target=time.sleep, args=(30,), daemon=True).start()
            threads += 1
    except (RuntimeError, OSError):
        pass
    return written > (256 << 20) or files > 5000 or threads > 500
