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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:
    from mujoco.batch import Batch

# Bound once: a module attribute lookup per call is measurable on the step path.
_jac_site = mujoco.mj_jacSite
_solve_m = mujoco.mj_solveM

@dataclass(slots=True)
class Rows:
    """J and J_M# = M^-1 J^T (J M^-1 J^T)^-1 of one state, eq. (2), as named floats.

    One object per WeightedPseudoinverse, filled in place by each ``update``: a law
    reads the fields it needs by name, as plain floats (the per-step path makes no
    object and no numpy call for them). Units: J's hinge columns [m/rad], its slide
    column [1]; J_M#'s hinge rows [rad/m], its slide row [1].
    """

    jx0: float = 0.0  # J row x (dp_x/dq_i), i = 0, 1, 2
    jx1: float = 0.0
    jx2: float = 0.0
    jy0: float = 0.0  # J row y (dp_y/dq_i)
    jy1: float = 0.0
    jy2: float = 0.0
    wx0: float = 0.0  # J_M# column x: the joint velocity of a unit p'_x, least energy
    wx1: float = 0.0
    wx2: float = 0.0
    wy0: float = 0.0  # J_M# column y
    wy1: float = 0.0
    wy2: float = 0.0


class WeightedPseudoinverse:
    """J_M#(q) of a site's planar (x, y) Jacobian, eq. (2), for a robot of 3 dofs.

    Call ``update`` once per control step (after mj_step1), then ``apply`` as often as
    needed at that state, or read the named floats of ``rows`` directly.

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
        # One buffer, so that one tolist() reads J and M^-1 J^T: rows 0-2 the site
        # Jacobian (world x, y, z), rows 3-4 M^-1 J_x^T and M^-1 J_y^T.
        self._buf = np.zeros((5, model.nv))
        self.jacp = self._buf[:3]  # (3, nv) site Jacobian
        self.J = self._buf[:2]  # (2, nv) task Jacobian: the x, y rows
        self.X = self._buf[3:]  # (2, nv) rows M^-1 J_k^T
        self._flat = self._buf.reshape(-1).data  # (15,) the same memory, flat
        self.damped = False  # whether the last update used the damped solve
        self.n_damped = 0  # number of damped updates since construction
        self.rows = Rows()  # the last update's floats, filled in place (see ``update``)

    def update(self, model: mujoco.MjModel, data: mujoco.MjData) -> Rows:
        """Compute J, M^-1 J^T, (J M^-1 J^T)^-1 and J_M# at the current state.

        Returns:
            ``rows`` (the same object at every call), its fields set: J (rows x and y)
            and J_M# (columns x and y), for callers that fuse their algebra with J_M#
            (eq. (6)).
        """
        _jac_site(model, data, self.jacp, None, self.site_id)
        _solve_m(model, data, self.X, self.J)
        jx0, jx1, jx2, jy0, jy1, jy2, _, _, _, mx0, mx1, mx2, my0, my1, my2 = \
            self._flat.tolist()
        # A = J M^-1 J^T (2x2, symmetric positive semi-definite).
        a: float = jx0 * mx0 + jx1 * mx1 + jx2 * mx2
        b: float = jx0 * my0 + jx1 * my1 + jx2 * my2
        d: float = jy0 * my0 + jy1 * my1 + jy2 * my2
        det = a * d - b * b
        # Smallest eigenvalue (= singular value) of the SPD A below s, without the sqrt:
        # (a + d)/2 - sqrt(((a - d)/2)^2 + b^2) < s  <=>  a + d < 2 s  or
        # det A < s (a + d - s).
        s = self.sigma_min
        if a + d < 2.0 * s or det < s * (a + d - s):
            a += self.damping
            d += self.damping
            det = a * d - b * b
            self.damped = True
            self.n_damped += 1
        else:
            self.damped = False
        inv = 1.0 / det
        ixx = d * inv  # (J M^-1 J^T)^-1, symmetric
        ixy = -b * inv
        iyy = a * inv
        r = self.rows
        r.jx0 = jx0
        r.jx1 = jx1
        r.jx2 = jx2
        r.jy0 = jy0
        r.jy1 = jy1
        r.jy2 = jy2
        # J_M# = M^-1 J^T (J M^-1 J^T)^-1: row i of M^-1 J^T times the 2x2 inverse.
        r.wx0 = mx0 * ixx + my0 * ixy
        r.wy0 = mx0 * ixy + my0 * iyy
        r.wx1 = mx1 * ixx + my1 * ixy
        r.wy1 = mx1 * ixy + my1 * iyy
        r.wx2 = mx2 * ixx + my2 * ixy
        r.wy2 = mx2 * ixy + my2 * iyy
        return r

    def apply(self, v0: float, v1: float) -> tuple[float, float, float]:
        """J_M# v for a task velocity v = (v0, v1) [m/s]; returns (3,) [rad/s, m/s, rad/s]."""
        r = self.rows
        return (r.wx0 * v0 + r.wy0 * v1, r.wx1 * v0 + r.wy1 * v1, r.wx2 * v0 + r.wy2 * v1)

    def matrix(self) -> np.ndarray:
        """J_M# (3, 2) at the last update (not on the per-step path)."""
        r = self.rows
        return np.array([[r.wx0, r.wy0], [r.wx1, r.wy1], [r.wx2, r.wy2]])


# No damping by default (a sigma_min alone only sets the flag).
def weighted_pseudoinverse(M: np.ndarray, J: np.ndarray, *,
                           sigma_min: float = 0.0,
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


class BatchedWeightedPseudoinverse:
    """J_M# of a site's planar Jacobian for nsim episodes at once, (nsim, ...) arrays.

    The batched form of ``WeightedPseudoinverse`` on a ``mujoco.batch.Batch`` stepped to
    the velocity stage, from fields MuJoCo computed for every episode:

    - J: what mj_jacSite returns, from ``cdof`` and ``subtree_com`` (mj_jac's own
      formula, cdof_lin + cdof_ang x (p - subtree_com[root]), over the site's dof chain);
    - M^-1 J^T: what mj_solveM returns, the sparse back-substitution on MuJoCo's own
      factor ``qLD`` / ``qLDiagInv`` (M = L^T D L), row by row of the nv dofs;
    - (J M^-1 J^T)^-1, with the damped solve where its smallest singular value is below
      ``sigma_min`` (the same test as the one-episode form).

    The buffers are component-major: each (nsim,) row one component over the episodes,
    contiguous, so that every numpy call's inner loop runs over the episodes (a
    call's dispatch costs more than its arithmetic at 200 episodes, and an inner loop
    over 2 or 3 components costs more per element). Both task directions go through
    one call where they can, as (2, nv, nsim) blocks: about 35 calls per update.

    Args:
        model: the compiled model (nv = 3; the batch's, or any of its episodes' models:
            they share the structure).
        batch: the persistent mujoco.batch.Batch the episodes run in.
        site_id: id of the end-effector site P.
        sigma_min: (nsim,) thresholds of the damped solve.
        damping: (nsim,) damping of that solve.

    Attributes:
        J: (nsim, 2, nv) the task Jacobian (x, y rows).
        X: (nsim, nv, 2) M^-1 J^T.
        inv: (nsim, 3) entries (0, 0), (0, 1), (1, 1) of (J M^-1 J^T)^-1.
        damped: (nsim,) whether the last update damped the solve.
    """

    def __init__(self, model: mujoco.MjModel, batch: Batch, site_id: int, *,
                 sigma_min: np.ndarray, damping: np.ndarray):
        if model.nv != 3:
            raise ValueError(f"expected a model with 3 dofs, got nv = {model.nv}")
        nsim, nv = int(batch.nsim), int(model.nv)
        self.site_id = int(site_id)
        body = int(model.site_bodyid[site_id])
        root = int(model.body_rootid[body])
        # The dofs that move the site's body: mj_jac's backward walk over dof_parentid.
        chain = []
        i = int(model.body_dofadr[body] + model.body_dofnum[body] - 1) \
            if model.body_dofnum[body] else -1
        b = body
        while i < 0 and b > 0:  # a body without dofs: its parent's
            b = int(model.body_parentid[b])
            if model.body_dofnum[b]:
                i = int(model.body_dofadr[b] + model.body_dofnum[b] - 1)
        while i >= 0:
            chain.append(i)
            i = int(model.dof_parentid[i])
        self._mask = None if len(chain) == nv else \
            np.isin(np.arange(nv), chain).astype(float)[:, None]
        # The factor's off-diagonal entries per row: (address in qLD, column), row i's
        # diagonal being its last entry (MuJoCo's CSR layout of M).
        self._rows = []
        for r in range(nv):
            start, count = int(model.M_rowadr[r]), int(model.M_rownnz[r])
            cols = model.M_colind[start:start + count].tolist()
            if cols[-1] != r:
                raise ValueError("expected the diagonal last in each row of MuJoCo's factor")
            self._rows.append([(start + k, int(c)) for k, c in enumerate(cols[:-1])])
        self.sigma_min = np.asarray(sigma_min, dtype=float)  # (nsim,)
        self.damping = np.asarray(damping, dtype=float)  # (nsim,)
        self._two_s = 2.0 * self.sigma_min
        # The batch's live fields and views of them, made once.
        self._cdof = batch.bind("cdof")  # (nsim, nv, 6): rotation, translation
        self._pT = batch.bind("site_xpos")[:, self.site_id].T  # (3, nsim) P [m]
        self._comT = batch.bind("subtree_com")[:, root].T  # (3, nsim) [m]
        self._qLD = batch.bind("qLD")  # (nsim, nM)
        self._dinvT = batch.bind("qLDiagInv").T  # (nv, nsim)
        # Component-major buffers. J_k,i of episode e at _JT[k, i, e], (M^-1 J^T)_i,k at
        # _XT[k, i, e]; J and X are (nsim, ...) views of them.
        self._cdT = np.zeros((6, nv, nsim))  # cdof component c of dof i at [c, i, e]
        # mj_jac, rows x and y of jacp_i = cdof_lin_i + cdof_ang_i x off (mju_cross):
        #   Jx_i = w1 oz - w2 oy + v_x,   Jy_i = w2 ox - w0 oz + v_y,
        # both at once as (w1, w2) (oz, ox) - (w2, w0) (oy, oz) + (v_x, v_y), with
        # off held as the rows (ox, oy, oz, ox) so that (oz, ox) and (oy, oz) are slices.
        cd = self._cdT
        self._w12, self._w20, self._vxy = cd[1:3], cd[2::-2], cd[3:5]  # (2, nv, nsim)
        self._off = np.zeros((4, nsim))
        self._zx, self._yz = self._off[2:4, None], self._off[1:3, None]  # (2, 1, nsim)
        self._JT = np.zeros((2, nv, nsim))
        self._XT = np.zeros((2, nv, nsim))
        self.J = self._JT.transpose(2, 0, 1)  # (nsim, 2, nv)
        self.X = self._XT.transpose(2, 1, 0)  # (nsim, nv, 2)
        self._tmp = np.zeros((2, nv, nsim))
        self._col = np.zeros((2, nsim))
        self._LT = np.zeros((int(model.nM), nsim))
        self._prod = np.zeros((2, 2, nv, nsim))  # J_k,i X_i,l at [k, l, i, e]
        self._A = np.zeros((2, 2, nsim))  # J M^-1 J^T
        self._trace = np.zeros(nsim)
        self._det = np.zeros(nsim)
        self._row = np.zeros(nsim)
        self._low = np.zeros(nsim, dtype=bool)
        self.damped = np.zeros(nsim, dtype=bool)
        self._invT = np.zeros((3, nsim))
        self.inv = self._invT.T  # (nsim, 3)

    def update(self) -> None:
        """J, M^-1 J^T and (J M^-1 J^T)^-1 of every episode at its current state."""
        JT, XT, tmp, col, off = self._JT, self._XT, self._tmp, self._col, self._off
        np.copyto(self._cdT, self._cdof.transpose(2, 1, 0))
        np.subtract(self._pT, self._comT, out=off[:3])
        off[3] = off[0]
        np.multiply(self._w12, self._zx, out=JT)
        np.multiply(self._w20, self._yz, out=tmp)
        JT -= tmp
        JT += self._vxy
        if self._mask is not None:
            JT *= self._mask
        # mj_solveM on the factor: x <- L^-T x, x <- D^-1 x, x <- L^-1 x (both columns).
        np.copyto(XT, JT)
        L = self._LT
        np.copyto(L, self._qLD.T)
        rows = self._rows
        for r in range(len(rows) - 1, 0, -1):
            for adr, c in rows[r]:
                np.multiply(L[adr], XT[:, r], out=col)
                XT[:, c] -= col
        XT *= self._dinvT
        for r in range(1, len(rows)):
            for adr, c in rows[r]:
                np.multiply(L[adr], XT[:, c], out=col)
                XT[:, r] -= col
        # A = J M^-1 J^T: A[k, l] = sum_i J_k,i X_i,l, summed in dof order.
        prod, A = self._prod, self._A
        np.multiply(JT[:, None], XT[None, :], out=prod)
        np.add(prod[:, :, 0], prod[:, :, 1], out=A)
        for i in range(2, prod.shape[2]):
            A += prod[:, :, i]
        a, b, d = A[0, 0], A[0, 1], A[1, 1]
        det, trace, row = self._det, self._trace, self._row
        s = self.sigma_min
        np.add(a, d, out=trace)
        np.multiply(a, d, out=det)
        np.multiply(b, b, out=row)
        det -= row
        # The smallest eigenvalue below s (the one-episode form's test, without the sqrt):
        # a + d < 2 s or det A < s (a + d - s).
        damped, low = self.damped, self._low
        np.less(trace, self._two_s, out=damped)
        np.subtract(trace, s, out=row)
        row *= s
        np.less(det, row, out=low)
        damped |= low
        if damped.any():
            add = np.where(damped, self.damping, 0.0)
            a += add
            d += add
            np.multiply(a, d, out=det)
            det -= b * b
        np.divide(1.0, det, out=det)
        inv = self._invT
        np.multiply(d, det, out=inv[0])
        np.multiply(b, det, out=inv[1])
        np.negative(inv[1], out=inv[1])
        np.multiply(a, det, out=inv[2])
