"""Views of an MjData's memory for the compiled kernels of the one-episode step.

Kept apart from sim.kernels (which imports numba) so that a module binds its views
without importing the compiler.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np


def main_buffer_view(data: mujoco.MjData, fields: Sequence[np.ndarray], *,
                     writeable: bool = False) -> tuple[np.ndarray, list[int]]:
    """One float64 view over ``fields`` of ``data``, and each one's offset in it.

    MuJoCo allocates every fixed-size field of mjData in one main buffer (mjdata.h:
    ``buffer``, "all pointers point in it", ``nbuffer`` bytes), so the span from the
    lowest field to the end of the highest is memory of that buffer, and a kernel can
    take the fields as one array and offsets (numba unboxes each array argument at
    every call: one array for seven fields is most of a one-episode call's cost). The
    view's memory is the MjData's: the caller keeps ``data`` alive as long as the view.
    Read-only unless ``writeable`` (a kernel that writes ctrl).

    Raises:
        ValueError: a field is not a C-contiguous float64 array at a whole number of
            float64 from the lowest, or the span is larger than the main buffer.
    """
    addr = [int(f.__array_interface__["data"][0]) for f in fields]
    lo = min(addr)
    hi = max(a + f.nbytes for a, f in zip(addr, fields, strict=True))
    for f, a in zip(fields, addr, strict=True):
        if f.dtype != np.float64 or not f.flags.c_contiguous or (a - lo) % 8:
            raise ValueError(f"expected C-contiguous float64 fields of one MjData, got "
                             f"dtype {f.dtype}, shape {f.shape} at byte {a - lo}")
    if hi - lo > int(data.nbuffer):
        raise ValueError(f"expected fields of the MjData's main buffer ({int(data.nbuffer)} "
                         f"bytes), got a span of {hi - lo} bytes")
    base = fields[addr.index(lo)].reshape(-1)
    view = np.lib.stride_tricks.as_strided(base, shape=((hi - lo) // 8,), strides=(8,),
                                           writeable=writeable)
    return view, [(a - lo) // 8 for a in addr]
