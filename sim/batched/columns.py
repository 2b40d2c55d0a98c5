"""The recording's columns of a batched run: float64 arrays mapped in one system call.

A batched run of 200 episodes of exercise 3 records about 400 MB (every step's q,
qdot, ctrl, qacc, command and signals, sim.batched). Allocated with ``np.empty``, that
memory is mapped page by page as the rows are first written, one fault at each new
page inside the stepping loop; on a virtual machine whose host backs the guest's
memory lazily, those faults were a fifth of the closed loop's time. ``empty`` maps the
same memory before the loop, in two ``madvise`` calls: huge pages asked for (as numpy
asks for any array of 4 MB or more), then every page populated for writing
(MADV_POPULATE_WRITE, Linux 5.14). The bytes are the same and the memory is what the
run writes anyway (each step's rows are one block across the episodes); only when the
pages are mapped changes. Elsewhere (another system, an older kernel, a small array)
it is ``np.empty``.
"""

from __future__ import annotations

import contextlib
import math
import mmap
import sys

import numpy as np

# [bytes] below this an array is np.empty's (numpy's own threshold for huge pages)
MIN_BYTES = 4 << 20
# madvise advice of Linux 5.14 (include/uapi/asm-generic/mman-common.h); not every
# Python's mmap module names it
MADV_POPULATE_WRITE = getattr(mmap, "MADV_POPULATE_WRITE", 23)


def empty(shape: tuple[int, ...]) -> np.ndarray:
    """An uninitialized float64 array of ``shape``, its memory mapped before it returns.

    Writable and C-contiguous, like np.empty's; its memory is an anonymous private
    mapping (the array's base), unmapped when the last view of it is gone.
    """
    size = math.prod(shape) * 8
    if size < MIN_BYTES or not sys.platform.startswith("linux"):
        return np.empty(shape)
    try:
        buffer = mmap.mmap(-1, size, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (OSError, ValueError, AttributeError):
        return np.empty(shape)
    with contextlib.suppress(OSError, AttributeError):  # no THP here: small pages
        buffer.madvise(mmap.MADV_HUGEPAGE)
    with contextlib.suppress(OSError):  # an older kernel: the pages fault in as written
        buffer.madvise(MADV_POPULATE_WRITE)
    return np.frombuffer(buffer, dtype=np.float64).reshape(shape)
