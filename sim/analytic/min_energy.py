"""Exercise 1's problem as posed: the joint velocity of least kinetic energy for a task.

The exam states [i] as a minimization::

    min_qdot  1/2 (qdot - w)^T M (qdot - w)   s.t.   J qdot = v,

with w = 0 for law [i]; law [ii], eq. (6), is the same problem with w = alpha grad H_obs
(its null-space term is the M-weighted projection of w). The solution of (2) and (6)
goes through the weighted pseudoinverse J_M# = M^-1 J^T (J M^-1 J^T)^-1; here the
problem is solved as it is posed, by its KKT system, so that a check built on this
module shares no formula with a law built on J_M#::

    [ M  J^T ] [ qdot   ]   [ M w ]
    [ J   0  ] [ lambda ] = [  v  ].

``kinetic_energy_excess`` measures how far a command is from the minimizer without
solving anything: with n spanning the null space of J (one column for the RPR's 2x3 J),
every qdot with J qdot = v is qdot* + beta n, and its kinetic energy exceeds the least
by (n^T M qdot)^2 / (2 n^T M n).

No MuJoCo here. Units: qdot [rad/s | m/s], M [kg m^2 | kg m | kg], T [J].
"""

from __future__ import annotations

import numpy as np


def least_energy_command(M: np.ndarray, J: np.ndarray, v: np.ndarray,
                         w: np.ndarray | None = None) -> np.ndarray:
    """Argmin 1/2 (qdot - w)^T M (qdot - w) s.t. J qdot = v, (n,), by the KKT system.

    Args:
        M: (n, n) inertia matrix, positive definite.
        J: (m, n) task Jacobian of full row rank, m < n.
        v: (m,) task velocity.
        w: (n,) preferred velocity (None: 0, law [i]).
    """
    M = np.asarray(M, float)
    J = np.asarray(J, float)
    n, m = M.shape[0], J.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = M
    K[:n, n:] = J.T
    K[n:, :n] = J
    rhs = np.zeros(n + m)
    if w is not None:
        rhs[:n] = M @ np.asarray(w, float)
    rhs[n:] = v
    return np.linalg.solve(K, rhs)[:n]


def null_vector(J: np.ndarray) -> np.ndarray:
    """A unit vector spanning the null space of a (2, 3) Jacobian: its rows' cross product."""
    n = np.cross(J[0], J[1])
    # The excess below is invariant to the scale of n: n * |n| is an equivalent mutant.
    return n / np.linalg.norm(n)  # pragma: no mutate


def kinetic_energy_excess(M: np.ndarray, J: np.ndarray, qdot: np.ndarray) -> float:
    """T(qdot) - min {T(x) : J x = J qdot} [J], for a (2, 3) J: 0 for the minimizer."""
    n = null_vector(J)
    Mn = np.asarray(M, float) @ n
    return float((Mn @ np.asarray(qdot, float)) ** 2 / (2.0 * (n @ Mn)))
