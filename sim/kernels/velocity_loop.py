"""Compiled kernel of sim.actuation.BatchedVelocityLoop: tau = M kv (q'_r - q') + c + g.

The numpy reference is BatchedVelocityLoop.reference; this kernel does its operations
in its order, one episode after the other, every intermediate a scalar: e = (q'_r - q')
kv, then per row i, ((M[i, 0] e_0 + M[i, 1] e_1) + M[i, 2] e_2) + bias_i, written into
the batch's ctrl. It reads MuJoCo's episode-major fields where they are (the numpy form
first gathers them into component-major rows).

``velocity_loop_one`` is the same torque for one MjData (sim.actuation.VelocityLoop's
step), whose reference is that step's Python floats: two array arguments (numba
unboxes each one at every call), the fields as offsets into one view of the MjData's
main buffer (sim.buffers.main_buffer_view), the command as three floats.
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


# Entries of ``ints`` of velocity_loop_one: the offsets in ``buf`` of qvel, M, qfrc_bias
# and ctrl, then ``full`` (9): the address in M of M[i, j] at 3 j + i.
ONE_QVEL, ONE_M, ONE_BIAS, ONE_CTRL, ONE_FULL = 0, 1, 2, 3, 4


@jit
def velocity_loop_one(buf: np.ndarray, ints: np.ndarray, r0: float, r1: float, r2: float,
                      kv: float) -> None:
    """One MjData's torque of the 3-dof velocity loop into its ctrl (``velocity_loop``'s sums).

    Args:
        buf: (n,) writeable float64 view of the MjData's main buffer over qvel, M,
            qfrc_bias and ctrl.
        ints: int64, the ONE_ entries.
        r0: q'_r of dof 0 [rad/s | m/s]; r1, r2 likewise.
        r1: q'_r of dof 1.
        r2: q'_r of dof 2.
        kv: the bandwidth [rad/s].
    """
    qv = ints[ONE_QVEL]
    m = ints[ONE_M]
    e0 = (r0 - buf[qv]) * kv
    e1 = (r1 - buf[qv + 1]) * kv
    e2 = (r2 - buf[qv + 2]) * kv
    for i in range(3):
        t = buf[m + ints[ONE_FULL + i]] * e0 + buf[m + ints[ONE_FULL + 3 + i]] * e1
        t += buf[m + ints[ONE_FULL + 6 + i]] * e2
        buf[ints[ONE_CTRL] + i] = t + buf[ints[ONE_BIAS] + i]
