"""The compiled form of controllers.stop_to_rest.BatchedStopToRest.numpy_tau."""

from __future__ import annotations

import numpy as np

from sim.kernels import jit


@jit
def tau(inv_T: np.ndarray, slope: np.ndarray, t: np.ndarray, M: np.ndarray, bias: np.ndarray,
         rows: np.ndarray, cols: np.ndarray, out: np.ndarray) -> None:
    """BatchedStopToRest.numpy_tau episode by episode, its operations in their order.

    inv_T (nsim,) 1 / T, slope (nsim, nv) the factor of (t/T - 1), t (nsim,) [s], M (nsim,
    nM) sparse (rows, cols: each stored entry's place), bias (nsim, nv); tau into out.
    """
    nsim, nv = out.shape
    for e in range(nsim):
        s = inv_T[e] * t[e] - 1.0
        if s > 0.0:  # min(s, 0): u vanishes from t = T on (a NaN stays NaN, as np.minimum)
            s = 0.0
        for j in range(nv):
            out[e, j] = bias[e, j]
        for k in range(rows.shape[0]):
            r, c = rows[k], cols[k]
            out[e, r] += M[e, k] * (slope[e, c] * s)
            if r != c:
                out[e, c] += M[e, k] * (slope[e, r] * s)
