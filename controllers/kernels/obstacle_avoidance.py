"""Compiled kernel of BatchedObstacleAvoidance, exercise 1 [ii], eq. (6), per episode.

The numpy reference is controllers.obstacle_avoidance.BatchedObstacleAvoidance with
``kernel=False`` (and the one-episode ObstacleAvoidance the formulas come from); this
kernel does the same operations in the same order, one episode after the other, with
every intermediate a scalar in registers: the task Jacobian from ``cdof`` and
``subtree_com`` (mj_jac's formula), M^-1 J^T by the back-substitution on MuJoCo's
factor ``qLD``, the 2x2 (J M^-1 J^T)^-1 with its damped solve, eq. (2)'s task
velocity, the clearance (7) of the rods, the switch test of footnote 2, the gradient
(8) with erratum E3, and eq. (6). Nothing is allocated in
the step; the results go to rows of one component-major (R, nsim) buffer (``OUT``).

The central differences at a switch (footnote 2) stay in Python (the episode's own
law): ``avoidance_step`` flags those episodes, the caller writes their gradient into
the buffer and ``avoidance_finish`` redoes eq. (6) for them.

``avoidance_step_one`` is the same step for one MjData (ObstacleAvoidance's): four array
arguments instead of eighteen, since numba's dispatch unboxes every array it is passed
(about 0.1 us each, most of a one-episode call). The MjData's fields are offsets into
one float64 view of its main buffer (``mjData.buffer``, in which MuJoCo places every
field of fixed size); the small integer tables and the constants are packed into one
array each (the ONE_ and FL_ layouts below), and the same ``_episode`` runs on views of
them.

Layout of ``par`` (P, nsim), the parameters, one row each: PAR rows below; of
``out`` (R, nsim): OUT rows below. Compiled by sim.kernels.jit: fastmath off (the
reference's bits), cached on disk where numba finds a writable place, else compiled in
memory.
"""

from __future__ import annotations

import math

import numpy as np

from sim.kernels import jit

# Rows of ``par`` (P, nsim): p'_d (2), kp, p(0) (2), t0, sigma_min, damping, P_obs (2),
# r, alpha, switch_tol, then the rods' half-lengths (k).
PAR_PDOT, PAR_KP, PAR_P0, PAR_T0, PAR_SIGMA, PAR_DAMP = 0, 2, 3, 5, 6, 7
PAR_CENTER, PAR_RADIUS, PAR_ALPHA, PAR_TOL, PAR_HALF = 8, 10, 11, 12, 13
# Rows of ``out`` (R, nsim) for nv = 3: q'_r (3), J_M# v (3), grad H (3), H, a (2, the
# closest point, also the previous step's for the switch test), J (2 x 3, row-major),
# M^-1 J^T (2 x 3: X[k, i] = (M^-1 J_k^T)_i), (J M^-1 J^T)^-1 (xx, xy, yy),
# y = (J M^-1 J^T)^-1 v (2), the task error p_d - P (2).
OUT_QDOT, OUT_TASK, OUT_GRAD, OUT_H, OUT_A, OUT_J, OUT_X, OUT_INV, OUT_Y, OUT_E = \
    0, 3, 6, 9, 10, 12, 18, 24, 27, 29
OUT_ROWS = 31
NV = 3

# Entries of ``ints`` (int64) of avoidance_step_one: the outputs link, damped and
# used_fd; the site's id and its root body; each field's offset in ``buf`` (and its rows
# where they vary: sites, bodies, entries of M, geoms); the numbers of factor entries
# and of rods; then the factor's entries (nfac x 3) and the rods (nrod x 2), as ``fac``
# and ``rods`` of avoidance_step.
ONE_LINK, ONE_DAMPED, ONE_FD, ONE_SITE, ONE_ROOT = 0, 1, 2, 3, 4
ONE_CDOF, ONE_XPOS, ONE_NSITE, ONE_COM, ONE_NBODY = 5, 6, 7, 8, 9
ONE_QLD, ONE_NM, ONE_DINV, ONE_GPOS, ONE_NGEOM, ONE_GMAT = 10, 11, 12, 13, 14, 15
ONE_NFAC, ONE_NROD, ONE_TABLES = 16, 17, 18


@jit
def _eq6(e: int, alpha: float, out: np.ndarray) -> None:
    """Eq. (6) of episode e from out's J, X, inverse, y and grad: q'_r and J_M# v."""
    g0 = out[OUT_GRAD, e]
    g1 = out[OUT_GRAD + 1, e]
    g2 = out[OUT_GRAD + 2, e]
    ixx = out[OUT_INV, e]
    ixy = out[OUT_INV + 1, e]
    iyy = out[OUT_INV + 2, e]
    y0 = out[OUT_Y, e]
    y1 = out[OUT_Y + 1, e]
    # J grad, summed in dof order, times alpha.
    js0 = (out[OUT_J, e] * g0 + out[OUT_J + 1, e] * g1 + out[OUT_J + 2, e] * g2) * alpha
    js1 = (out[OUT_J + 3, e] * g0 + out[OUT_J + 4, e] * g1 + out[OUT_J + 5, e] * g2) * alpha
    # z = y - alpha (J M^-1 J^T)^-1 J grad, as the reference: (y - i_x. js_x) - i_.y js_y.
    z0 = y0 - ixx * js0 - ixy * js1
    z1 = y1 - ixy * js0 - iyy * js1
    for i in range(NV):
        x0 = out[OUT_X + i, e]
        x1 = out[OUT_X + NV + i, e]
        out[OUT_TASK + i, e] = x0 * y0 + x1 * y1  # J_M# v = M^-1 J^T y
        out[OUT_QDOT + i, e] = x0 * z0 + x1 * z1 + alpha * out[OUT_GRAD + i, e]


@jit
def _episode(e: int, cdof: np.ndarray, site_xpos: np.ndarray, subtree_com: np.ndarray,
             qld: np.ndarray, dinv: np.ndarray, gpos: np.ndarray, gmat: np.ndarray,
             time: np.ndarray, ints: np.ndarray, mask: np.ndarray, fac: np.ndarray,
             rods: np.ndarray, coef: np.ndarray, par: np.ndarray, out: np.ndarray,
             link: np.ndarray, damped: np.ndarray, used_fd: np.ndarray) -> None:
    """Eq. (6) of episode e at its current state (the arguments: ``avoidance_step``'s)."""
    site, root = ints[0], ints[1]
    nk = rods.shape[0]
    nfac = fac.shape[0]
    # J: rows x and y of cdof_lin + cdof_ang x (P - subtree_com[root]) (mj_jac).
    ox = site_xpos[e, site, 0] - subtree_com[e, root, 0]
    oy = site_xpos[e, site, 1] - subtree_com[e, root, 1]
    oz = site_xpos[e, site, 2] - subtree_com[e, root, 2]
    for i in range(NV):
        w0 = cdof[e, i, 0]
        w1 = cdof[e, i, 1]
        w2 = cdof[e, i, 2]
        jx = w1 * oz - w2 * oy + cdof[e, i, 3]
        jy = w2 * ox - w0 * oz + cdof[e, i, 4]
        jx *= mask[i]
        jy *= mask[i]
        out[OUT_J + i, e] = jx
        out[OUT_J + NV + i, e] = jy
        out[OUT_X + i, e] = jx
        out[OUT_X + NV + i, e] = jy
    # mj_solveM on the factor, both columns: x <- L^-T x, x <- D^-1 x, x <- L^-1 x.
    for n in range(nfac - 1, -1, -1):
        r, adr, c = fac[n, 0], fac[n, 1], fac[n, 2]
        for k in range(2):
            out[OUT_X + k * NV + c, e] -= qld[e, adr] * out[OUT_X + k * NV + r, e]
    for i in range(NV):
        out[OUT_X + i, e] *= dinv[e, i]
        out[OUT_X + NV + i, e] *= dinv[e, i]
    for n in range(nfac):
        r, adr, c = fac[n, 0], fac[n, 1], fac[n, 2]
        for k in range(2):
            out[OUT_X + k * NV + r, e] -= qld[e, adr] * out[OUT_X + k * NV + c, e]
    # A = J M^-1 J^T, summed in dof order; the damped test without the sqrt.
    a = 0.0
    b = 0.0
    d = 0.0
    for i in range(NV):
        jx = out[OUT_J + i, e]
        jy = out[OUT_J + NV + i, e]
        if i == 0:
            a = jx * out[OUT_X + i, e]
            b = jx * out[OUT_X + NV + i, e]
            d = jy * out[OUT_X + NV + i, e]
        else:
            a += jx * out[OUT_X + i, e]
            b += jx * out[OUT_X + NV + i, e]
            d += jy * out[OUT_X + NV + i, e]
    s = par[PAR_SIGMA, e]
    trace = a + d
    det = a * d - b * b
    low = trace < 2.0 * s or det < (trace - s) * s
    damped[e] = low
    if low:
        a += par[PAR_DAMP, e]
        d += par[PAR_DAMP, e]
        det = a * d - b * b
    det = 1.0 / det
    ixx = d * det
    ixy = -(b * det)
    iyy = a * det
    out[OUT_INV, e] = ixx
    out[OUT_INV + 1, e] = ixy
    out[OUT_INV + 2, e] = iyy
    # Eq. (2)'s task velocity v = p'_d + kp (p(0) + p'_d t - P), and y = A^-1 v.
    t = time[e] - par[PAR_T0, e]
    px = site_xpos[e, site, 0]
    py = site_xpos[e, site, 1]
    vx = par[PAR_PDOT, e]
    vy = par[PAR_PDOT + 1, e]
    e0 = vx * t + par[PAR_P0, e] - px
    e1 = vy * t + par[PAR_P0 + 1, e] - py
    out[OUT_E, e] = e0
    out[OUT_E + 1, e] = e1
    v0 = par[PAR_KP, e] * e0 + vx
    v1 = par[PAR_KP, e] * e1 + vy
    y0 = ixx * v0 + ixy * v1
    y1 = ixy * v0 + iyy * v1
    out[OUT_Y, e] = y0
    out[OUT_Y + 1, e] = y1
    # Clearance (7): each rod centre + s z, s = (P_obs - centre) . z clamped to [-h, h];
    # the closest rod (the first wins a tie) and the next one.
    cx = par[PAR_CENTER, e]
    cy = par[PAR_CENTER + 1, e]
    best = np.inf
    second = np.inf
    kbest = 0
    ax = ay = bx = by = np.nan
    for k in range(nk):
        g = rods[k, 0]
        x = gpos[e, g, 0]
        y = gpos[e, g, 1]
        zx = gmat[e, g, 2]
        zy = gmat[e, g, 5]
        h = par[PAR_HALF + k, e]
        sk = (cx - x) * zx + (cy - y) * zy
        sk = min(sk, h)
        sk = max(sk, -h)
        qx = sk * zx + x
        qy = sk * zy + y
        dx = qx - cx
        dy = qy - cy
        dist = dx * dx + dy * dy
        if dist < best:
            second, bx, by = best, ax, ay
            best, kbest, ax, ay = dist, k, qx, qy
        elif dist < second:
            second, bx, by = dist, qx, qy
    norm = math.sqrt(best)
    gap = math.sqrt(second) - norm
    lk = rods[kbest, 1]
    link[e] = lk
    out[OUT_H, e] = norm - par[PAR_RADIUS, e]
    # Footnote 2: the closest point jumped, or two links tie at distinct points.
    tol = par[PAR_TOL, e]
    fd = math.hypot(ax - out[OUT_A, e], ay - out[OUT_A + 1, e]) > tol
    fd = fd or (gap < tol and math.hypot(bx - ax, by - ay) > tol) or norm <= 1e-12
    used_fd[e] = fd
    out[OUT_A, e] = ax
    out[OUT_A + 1, e] = ay
    # Eq. (8), erratum E3: (da/dq)^T n, da/dq_i = m_i J_P,i + r_i z x (a - P).
    nx = (ax - cx) / norm
    ny = (ay - cy) / norm
    w = (ax - px) * ny - (ay - py) * nx  # (z x (a - P)) . n [m]
    for i in range(NV):
        out[OUT_GRAD + i, e] = ((out[OUT_J + i, e] * nx + out[OUT_J + NV + i, e] * ny)
                                * coef[lk, i] + coef[lk, NV + i] * w)
    _eq6(e, par[PAR_ALPHA, e], out)


@jit
def avoidance_step_one(buf: np.ndarray, ints: np.ndarray, fl: np.ndarray,
                       out: np.ndarray) -> int:
    """Eq. (6) of one MjData's episode: ``avoidance_step`` on views of packed arguments.

    Args:
        buf: (n,) float64 view of the MjData's main buffer, over its fields cdof,
            site_xpos, subtree_com, qLD, qLDiagInv, geom_xpos and geom_xmat.
        ints: int64, the ONE_ entries (the outputs link, damped, used_fd written).
        fl: float64, the PAR rows (P = PAR_HALF + nrod values), the time [s], the mask
            (nv) and coef (nrod x 2 nv, row-major), as avoidance_step's.
        out: (R, 1) the results (OUT rows), as avoidance_step's.

    Returns:
        1 if the gradient must be central differences (footnote 2), else 0.
    """
    nfac = ints[ONE_NFAC]
    nrod = ints[ONE_NROD]
    o = ints[ONE_CDOF]
    cdof = buf[o:o + NV * 6].reshape((1, NV, 6))
    o, n = ints[ONE_XPOS], ints[ONE_NSITE]
    site_xpos = buf[o:o + 3 * n].reshape((1, n, 3))
    o, n = ints[ONE_COM], ints[ONE_NBODY]
    subtree_com = buf[o:o + 3 * n].reshape((1, n, 3))
    o, n = ints[ONE_QLD], ints[ONE_NM]
    qld = buf[o:o + n].reshape((1, n))
    o = ints[ONE_DINV]
    dinv = buf[o:o + NV].reshape((1, NV))
    o, n = ints[ONE_GPOS], ints[ONE_NGEOM]
    gpos = buf[o:o + 3 * n].reshape((1, n, 3))
    o = ints[ONE_GMAT]
    gmat = buf[o:o + 9 * n].reshape((1, n, 9))
    o = ONE_TABLES
    fac = ints[o:o + 3 * nfac].reshape((nfac, 3))
    o += 3 * nfac
    rods = ints[o:o + 2 * nrod].reshape((nrod, 2))
    p = PAR_HALF + nrod
    par = fl[:p].reshape((p, 1))
    coef = fl[p + 1 + NV:p + 1 + NV + 2 * NV * nrod].reshape((nrod, 2 * NV))
    _episode(0, cdof, site_xpos, subtree_com, qld, dinv, gpos, gmat, fl[p:p + 1],
             ints[ONE_SITE:ONE_ROOT + 1], fl[p + 1:p + 1 + NV], fac, rods, coef, par, out,
             ints[ONE_LINK:ONE_LINK + 1], ints[ONE_DAMPED:ONE_DAMPED + 1],
             ints[ONE_FD:ONE_FD + 1])
    return ints[ONE_FD]


@jit
def avoidance_finish(ids: np.ndarray, par: np.ndarray, out: np.ndarray) -> None:
    """Eq. (6) again for the episodes ``ids`` (int64), after their gradient was replaced."""
    for n in range(ids.shape[0]):
        e = ids[n]
        _eq6(e, par[PAR_ALPHA, e], out)


@jit
def avoidance_step(cdof: np.ndarray, site_xpos: np.ndarray, subtree_com: np.ndarray,
                   qld: np.ndarray, dinv: np.ndarray, gpos: np.ndarray, gmat: np.ndarray,
                   time: np.ndarray, ints: np.ndarray, mask: np.ndarray, fac: np.ndarray,
                   rods: np.ndarray, coef: np.ndarray, par: np.ndarray, out: np.ndarray,
                   link: np.ndarray, damped: np.ndarray, used_fd: np.ndarray) -> int:
    """Eq. (6) of every episode at its current state (the batch at the velocity stage).

    One episode after the other on the calling thread: at 200 episodes the work is
    about 20 us, less than what starting numba's threads costs, and threads of numba
    beside the batch's own pool fight it for the cores.

    Args:
        cdof: (nsim, nv, 6) the batch's cdof (rotation, translation).
        site_xpos: (nsim, nsite, 3) its site positions [m].
        subtree_com: (nsim, nbody, 3) its subtree centres of mass [m].
        qld: (nsim, nM) its factor L of M = L^T D L (MuJoCo's qLD).
        dinv: (nsim, nv) its 1/D (qLDiagInv).
        gpos: (nsim, ngeom, 3) its geom centres [m].
        gmat: (nsim, ngeom, 9) its geom frames.
        time: (nsim,) its times [s].
        ints: (2,) the site's id and its body's root body.
        mask: (nv,) 1 for the dofs that move the site's body, else 0.
        fac: (n, 3) the factor's off-diagonal entries (row, address in qLD, column),
            rows in increasing order.
        rods: (k, 2) each rod's geom id and link index.
        coef: (links, 2 nv) m_i, r_i of each link (da/dq_i = m_i J_P,i + r_i z x (a - P)).
        par: (P, nsim) the parameters (PAR rows).
        out: (R, nsim) the results (OUT rows); its closest-point rows hold the previous
            step's on entry (nan before a first step).
        link: (nsim,) int64, the closest link.
        damped: (nsim,) bool, whether the solve was damped.
        used_fd: (nsim,) bool, the episodes whose gradient must be central differences
            (footnote 2): their q'_r is to be redone by ``avoidance_finish``.

    Returns:
        The number of episodes flagged in ``used_fd``.
    """
    n_fd = 0
    for e in range(out.shape[1]):
        _episode(e, cdof, site_xpos, subtree_com, qld, dinv, gpos, gmat, time, ints, mask,
                 fac, rods, coef, par, out, link, damped, used_fd)
        if used_fd[e]:
            n_fd += 1
    return n_fd
