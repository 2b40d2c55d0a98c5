"""Inertia-weighted pseudoinverse J_M# = M^-1 J^T (J M^-1 J^T)^-1 of eq. (2).

J_M# p'_d is the joint velocity of least kinetic energy T = 1/2 q'^T M q' among those
with J q' = p'_d. The fast path reads J from MuJoCo (mj_jacSite), applies M^-1 through
mj_solveM on the factorization mj_step1 already computed (no inverse of M), and does
the 2x2 algebra in plain floats. Where the smallest singular value of the 2x2
J M^-1 J^T falls under ``sigma_min`` it solves (J M^-1 J^T + damping I) instead, and
counts it: the command stays bounded near a singularity, never dividing by ~0.

``weighted_pseudoinverse`` is the plain numpy reference of the same law.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

# Bound once: a module attribute lookup per call is measurable on the step path.
_jac_site = mujoco.mj_jacSite
_solve_m = mujoco.mj_solveM

# What ``update`` returns: J rows, M^-1 J^T rows (as lists) and (J M^-1 J^T)^-1 entries.
Rows = tuple[list[float], list[float], list[float], list[float], float, float, float]


class WeightedPseudoinverse:
    """J_M#(q) of a site's planar (x, y) Jacobian, eq. (2), for a robot of 3 dofs.

    Call ``update`` once per control step (after mj_step1), then ``apply`` as often as
    needed at that state (or use the floats ``update`` returns directly).

    Args:
        model: the compiled model (nv = 3).
        site: name of the end-effector site P.
        sigma_min: smallest singular value of J M^-1 J^T below which the solve is damped
            [1/kg] (mixed units across entries).
        damping: added to the diagonal of J M^-1 J^T in the damped solve [1/kg].
    """

    def __init__(self, model: mujoco.MjModel, site: str = "ee", *, sigma_min: float,
                 damping: float):
        if model.nv != 3:
            raise ValueError(f"expected a model with 3 dofs, got nv = {model.nv}")
        self.site_id = model.site(site).id
        self.sigma_min = float(sigma_min)
        self.damping = float(damping)
        self.jacp = np.zeros((3, model.nv))  # (3, nv) site Jacobian, world x, y, z
        self.J = self.jacp[:2]  # (2, nv) task Jacobian: a view on the x, y rows
        self.X = np.zeros((2, model.nv))  # (2, nv) rows M^-1 J_k^T
        self.damped = False  # whether the last update used the damped solve
        self.n_damped = 0  # number of damped updates since construction
        # (J M^-1 J^T)^-1, symmetric: entries (0, 0), (0, 1), (1, 1).
        self._ia = self._ib = self._id = 0.0
        self._x0: list[float] = [0.0, 0.0, 0.0]
        self._x1: list[float] = [0.0, 0.0, 0.0]
        self._j0: list[float] = [0.0, 0.0, 0.0]
        self._j1: list[float] = [0.0, 0.0, 0.0]

    def update(self, model: mujoco.MjModel, data: mujoco.MjData) -> Rows:
        """Compute J, M^-1 J^T and (J M^-1 J^T)^-1 at the current state.

        Returns:
            (J row x (3,), J row y (3,), M^-1 J_x^T (3,), M^-1 J_y^T (3,), and the
            entries (0, 0), (0, 1), (1, 1) of the symmetric (J M^-1 J^T)^-1), as plain
            floats, for callers that fuse their algebra with J_M# (eq. (6)).
        """
        _jac_site(model, data, self.jacp, None, self.site_id)
        _solve_m(model, data, self.X, self.J)
        j0, j1 = self._j0, self._j1 = self.J.tolist()
        x0, x1 = self._x0, self._x1 = self.X.tolist()
        a0, a1, a2 = j0
        b0, b1, b2 = j1
        u0, u1, u2 = x0
        w0, w1, w2 = x1
        # A = J M^-1 J^T (2x2, symmetric positive semi-definite).
        a = a0 * u0 + a1 * u1 + a2 * u2
        b = a0 * w0 + a1 * w1 + a2 * w2
        d = b0 * w0 + b1 * w1 + b2 * w2
        # Smallest eigenvalue = smallest singular value of the SPD A.
        half = 0.5 * (a - d)
        if 0.5 * (a + d) - math.sqrt(half * half + b * b) < self.sigma_min:
            a += self.damping
            d += self.damping
            self.damped = True
            self.n_damped += 1
        else:
            self.damped = False
        det = a * d - b * b
        ia, ib, id_ = self._ia, self._ib, self._id = d / det, -b / det, a / det
        return j0, j1, x0, x1, ia, ib, id_

    def apply(self, v0: float, v1: float) -> tuple[float, float, float]:
        """J_M# v for a task velocity v = (v0, v1) [m/s]; returns (3,) [rad/s, m/s, rad/s]."""
        y0 = self._ia * v0 + self._ib * v1
        y1 = self._ib * v0 + self._id * v1
        x0, x1 = self._x0, self._x1
        return (x0[0] * y0 + x1[0] * y1, x0[1] * y0 + x1[1] * y1, x0[2] * y0 + x1[2] * y1)

    def task_of(self, g0: float, g1: float, g2: float) -> tuple[float, float]:
        """J g for a joint vector g (3,): its task velocity [m/s]."""
        j0, j1 = self._j0, self._j1
        return (j0[0] * g0 + j0[1] * g1 + j0[2] * g2, j1[0] * g0 + j1[1] * g1 + j1[2] * g2)

    def matrix(self) -> np.ndarray:
        """J_M# (3, 2) at the last update (not on the per-step path)."""
        inv = np.array([[self._ia, self._ib], [self._ib, self._id]])
        return self.X.T @ inv


def weighted_pseudoinverse(M: np.ndarray, J: np.ndarray, *, sigma_min: float = 0.0,
                           damping: float = 0.0) -> tuple[np.ndarray, bool]:
    """Reference J_M# = M^-1 J^T (J M^-1 J^T)^-1, eq. (2), in plain numpy.

    Args:
        M: (n, n) inertia matrix.
        J: (m, n) task Jacobian.
        sigma_min: below this smallest singular value of J M^-1 J^T, damp.
        damping: added to the diagonal of J M^-1 J^T when damped.

    Returns:
        (n, m) J_M#, and whether the damped solve was used.
    """
    X = np.linalg.solve(M, J.T)  # (n, m) M^-1 J^T
    A = J @ X  # (m, m)
    damped = bool(np.linalg.svd(A, compute_uv=False).min() < sigma_min)
    if damped:
        A = A + damping * np.eye(len(A))
    return X @ np.linalg.inv(A), damped


def pseudoinverse(J: np.ndarray) -> np.ndarray:
    """Plain (unweighted) pseudoinverse J# = J^T (J J^T)^-1 (n, m): minimum-norm q'."""
    return J.T @ np.linalg.inv(J @ J.T)
