"""The symbolic derivation (sympy): each exam robot derived cold, and loaded from its cache."""

from __future__ import annotations

import os
import tempfile

from sim.bench.timing import Figure


def symbolic_derivation(target_s: float = 5.0) -> list[Figure]:
    """Cold derivation of each exam robot (sympy, no cache) and its warm load from the cache."""
    from sim import symbolic  # sympy, for this figure alone
    from sim.symbolic import cache  # sympy

    figures = []
    with tempfile.TemporaryDirectory() as tmp:
        previous = os.environ.get(cache.ENV)
        os.environ[cache.ENV] = tmp
        try:
            for name in symbolic.DESCRIPTIONS:
                symbolic._MEMO.clear()
                cold = symbolic.derive(name)  # empty cache folder: derived, then stored
                symbolic._MEMO.clear()
                warm = symbolic.derive(name)  # read back from the cache file
                assert not cold.cached and warm.cached
                figures.append(Figure(f"symbolic_derive_cold_s_{name}", cold.seconds, target_s, "s",
                                      detail=f"warm (from the cache) {warm.seconds * 1e3:.0f} ms"))
        finally:
            symbolic._MEMO.clear()
            if previous is None:
                os.environ.pop(cache.ENV, None)
            else:
                os.environ[cache.ENV] = previous
    return figures
