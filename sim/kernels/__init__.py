"""Compiled kernels (numba) of the fast paths, and the one way they are compiled.

``jit`` is numba.njit with the project's settings: fastmath off (a kernel gives its
numpy reference's bits: no reassociation, no fused multiply-add) and the machine code
cached on disk where numba finds a writable place (NUMBA_CACHE_DIR, the package's
__pycache__, the user's cache directory), so that a later process loads it instead of
compiling it. Where none is writable (a read-only install under a sandbox without a
home), numba refuses cache=True when the function is decorated; the kernel is then
compiled in memory in each process, never refused.

Each kernel keeps the numpy form it compiles as its reference, and a test holds the two
to 1e-12: the judge's here (sim.kernels.velocity_loop), the laws' in controllers.kernels.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar, cast

import numba

_F = TypeVar("_F", bound=Callable[..., object])


def jit(fn: _F) -> _F:
    """numba.njit, cached on disk where numba finds a writable cache, else in memory."""
    try:
        return cast(_F, numba.njit(cache=True, nogil=True, fastmath=False)(fn))
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return cast(_F, numba.njit(cache=False, nogil=True, fastmath=False)(fn))
