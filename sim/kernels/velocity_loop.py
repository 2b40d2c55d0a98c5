"""Compiled kernel of sim.actuation.BatchedVelocityLoop: tau = M kv (q'_r - q') + c + g.

The numpy reference is BatchedVelocityLoop.reference; this kernel does its operations
in its order, one episode after the other, every intermediate a scalar: e = (q'_r - q')
kv, then per row i, ((M[i, 0] e_0 + M[i, 1] e_1) + M[i, 2] e_2) + bias_i, written into
the batch's ctrl. It reads MuJoCo's episode-major fields where they are (the numpy form
first gathers them into component-major rows).
"""

from __future__ import annotations

import numpy as np

from sim.kernels import jit


@jit
def velocity_loop(qdot_r: np.ndarray, qvel: np.ndarray, M: np.ndarray, bias: np.ndarray,
                  kv: np.ndarray, full: np.ndarray, ctrl: np.ndarray) -> None:
    """Every episode's torque of the 3-dof velocity loop into ``ctrl``.

    Args:
        qdot_r: (3, nsim) the commands q'_r (component-major).
        qvel: (nsim, 3) the batch's qvel.
        M: (nsim, nM) the batch's sparse M.
        bias: (nsim, 3) the batch's qfrc_bias.
        kv: (nsim,) each episode's bandwidth [rad/s].
        full: (9,) int64, the address in M of M[i, j] at 3 j + i.
        ctrl: (nsim, 3) the batch's ctrl, written.
    """
    for e in range(qvel.shape[0]):
        k = kv[e]
        e0 = (qdot_r[0, e] - qvel[e, 0]) * k
        e1 = (qdot_r[1, e] - qvel[e, 1]) * k
        e2 = (qdot_r[2, e] - qvel[e, 2]) * k
        for i in range(3):
            t = M[e, full[i]] * e0 + M[e, full[3 + i]] * e1
            t += M[e, full[6 + i]] * e2
            ctrl[e, i] = t + bias[e, i]
