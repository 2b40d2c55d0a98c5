"""Closed forms of the planar RPR robot of exercise 1, with errata E1 and E2 applied.

The robot moves on a horizontal plane; its links are uniform thin rods (centre of mass
at mid-length, barycentric inertia m l^2 / 12) and it carries a payload (mp, Ip) at the
end effector P. Joint 1 is revolute, joint 2 slides link 2 through the end of link 1
(perpendicular to it, link 2 spans q2 - l2 ... q2), joint 3 is revolute at the end of
link 2. Notation of the exam: c1 = cos q1, s13 = sin(q1 + q3), ...

Everything here is the exam's algebra, written once and independent of MuJoCo; the
tests compare it with MuJoCo at random states. Functions that take ``q`` accept a
single configuration (3,) and, where noted, a batch (..., 3).
"""

from __future__ import annotations

import math

import numpy as np

from sim.params import RPRParams

LINKS = ("link1", "link2", "link3")
"""Names of the three links, in the order used by link_segments and point_jacobian."""


def fk(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """End-effector position p = f(q) [m], the direct kinematics above eq. (3).

    Args:
        p: robot parameters.
        q: (..., 3) joint positions [rad, m, rad].

    Returns:
        (..., 2) position of P in the plane [m].
    """
    return link_points(p, q)[..., 4, :]


def jacobian(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """Task Jacobian J(q) = df/dq, eq. (3), with erratum E1 (J[0, 1] = -s1, not -s2).

    Args:
        p: robot parameters.
        q: (3,) joint positions [rad, m, rad].

    Returns:
        (2, 3) Jacobian [m/rad, 1, m/rad].
    """
    q1, q2, q3 = (float(x) for x in q)
    c1, s1 = math.cos(q1), math.sin(q1)
    c13, s13 = math.cos(q1 + q3), math.sin(q1 + q3)
    l1, l3 = p.l1, p.l3
    return np.array([
        [-(l1 * s1 + q2 * c1 + l3 * s13), -s1, -l3 * s13],
        [l1 * c1 - q2 * s1 + l3 * c13, c1, l3 * c13],
    ])


def _inertia_constants(p: RPRParams) -> tuple[float, float, float]:
    """(m_tot, k, m33) shared by the entries of eq. (4).

    m_tot = m2 + m3 + mp [kg]; k = m3 l3/2 + mp l3 [kg m] (the coefficient of c3 and s3);
    m33 = m3 l3^2/3 + Ip + mp l3^2 [kg m^2], which is also the constant part of m13.
    """
    m_tot = p.m2 + p.m3 + p.mp
    k = p.m3 * p.l3 / 2.0 + p.mp * p.l3
    m33 = p.m3 * p.l3**2 / 3.0 + p.Ip + p.mp * p.l3**2
    return m_tot, k, m33


def mass_matrix(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """Inertia matrix M(q), eq. (4), extracted from T = T1 + T2 + T3 + Tp.

    Erratum E2 (the cross term of ||v_p||^2 is 2 l3 (l3 + l1 c3 + q2 s3) q1' q3') is
    already applied in the printed m13, which is used as is.

    Args:
        p: robot parameters.
        q: (3,) joint positions [rad, m, rad].

    Returns:
        (3, 3) symmetric positive definite M(q) [kg m^2, kg m, kg; ...].
    """
    _, q2, q3 = (float(x) for x in q)
    c3, s3 = math.cos(q3), math.sin(q3)
    l1, l2, l3 = p.l1, p.l2, p.l3
    m_tot, k, m33 = _inertia_constants(p)
    m11 = (p.m1 * l1**2 / 3.0
           + p.m2 * (l1**2 + l2**2 / 3.0 + q2**2 - l2 * q2)
           + p.m3 * (l1**2 + l3**2 / 3.0 + q2**2)
           + p.Ip + p.mp * (l1**2 + l3**2 + q2**2)
           + 2.0 * k * (l1 * c3 + q2 * s3))
    m12 = m_tot * l1 + k * c3
    m13 = m33 + k * (l1 * c3 + q2 * s3)
    m22 = m_tot
    m23 = k * c3
    return np.array([
        [m11, m12, m13],
        [m12, m22, m23],
        [m13, m23, m33],
    ])


def mass_matrix_derivatives(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """Partial derivatives of eq. (4): out[i, j, k] = d m_ij / d q_k.

    M depends on q2 and q3 only.

    Args:
        p: robot parameters.
        q: (3,) joint positions [rad, m, rad].

    Returns:
        (3, 3, 3) array.
    """
    _, q2, q3 = (float(x) for x in q)
    c3, s3 = math.cos(q3), math.sin(q3)
    l1, l2 = p.l1, p.l2
    _, k, _ = _inertia_constants(p)
    d = np.zeros((3, 3, 3))
    d[0, 0, 1] = p.m2 * (2.0 * q2 - l2) + 2.0 * (p.m3 + p.mp) * q2 + 2.0 * k * s3
    d[0, 0, 2] = 2.0 * k * (q2 * c3 - l1 * s3)
    d[0, 1, 2] = d[1, 0, 2] = -k * s3
    d[0, 2, 1] = d[2, 0, 1] = k * s3
    d[0, 2, 2] = d[2, 0, 2] = k * (q2 * c3 - l1 * s3)
    d[1, 2, 2] = d[2, 1, 2] = -k * s3
    return d


def christoffel(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """Christoffel symbols of the first kind of M(q).

    Gamma[i, j, k] = 1/2 (d m_ij/d q_k + d m_ik/d q_j - d m_jk/d q_i), so that
    c_i(q, q') = sum_jk Gamma[i, j, k] q'_j q'_k.

    Returns:
        (3, 3, 3) array.
    """
    d = mass_matrix_derivatives(p, q)
    return 0.5 * (d + d.transpose(0, 2, 1) - d.transpose(2, 0, 1))


def coriolis(p: RPRParams, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Centrifugal and Coriolis terms c(q, q') of M q'' + c + g = tau, from eq. (4).

    Args:
        p: robot parameters.
        q: (3,) joint positions [rad, m, rad].
        qdot: (3,) joint velocities [rad/s, m/s, rad/s].

    Returns:
        (3,) generalized forces [N m, N, N m].
    """
    qd = np.asarray(qdot, dtype=float)
    return np.einsum("ijk,j,k->i", christoffel(p, q), qd, qd)


def gravity(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """Gravity term g(q) = 0: the robot moves on a horizontal plane (axes vertical)."""
    return np.zeros(3)


def kinetic_energy(p: RPRParams, q: np.ndarray, qdot: np.ndarray) -> float:
    """T = 1/2 q'^T M(q) q' [J], the cost minimized by eq. (2)."""
    qd = np.asarray(qdot, dtype=float)
    return 0.5 * float(qd @ mass_matrix(p, q) @ qd)


def link_points(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """Points of the robot body [m], rows in this order.

    0. O: the base, joint 1.
    1. E1: the end of link 1, (l1 c1, l1 s1), where link 2 slides through.
    2. A: the lower end of link 2, (l1 c1 - (q2 - l2) s1, l1 s1 + (q2 - l2) c1) (Fig. 3).
    3. Q3: the upper end of link 2, joint 3.
    4. P: the end effector, f(q).

    Args:
        p: robot parameters.
        q: (..., 3) joint positions [rad, m, rad].

    Returns:
        (..., 5, 2) positions [m].
    """
    q = np.asarray(q, dtype=float)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    c1, s1 = np.cos(q1), np.sin(q1)
    c13, s13 = np.cos(q1 + q3), np.sin(q1 + q3)
    e1 = np.stack([p.l1 * c1, p.l1 * s1], axis=-1)
    normal = np.stack([-s1, c1], axis=-1)  # direction of link 2
    a = e1 + (q2 - p.l2)[..., None] * normal
    q3pt = e1 + q2[..., None] * normal
    ee = q3pt + p.l3 * np.stack([c13, s13], axis=-1)
    origin = np.zeros_like(e1)
    return np.stack([origin, e1, a, q3pt, ee], axis=-2)


def link_segments(p: RPRParams, q: np.ndarray) -> np.ndarray:
    """The three links as thin-rod segments [m]: (O, E1), (A, Q3), (Q3, P).

    Returns:
        (..., 3, 2, 2): [link, start/end, x/y].
    """
    pts = link_points(p, q)
    return np.stack([pts[..., 0:2, :], pts[..., 2:4, :], pts[..., 3:5, :]], axis=-3)


def point_jacobian(p: RPRParams, q: np.ndarray, link: int, u: float) -> np.ndarray:
    """Jacobian d a / d q of the point of ``link`` at fraction ``u`` of its segment.

    The point is fixed on the link (it moves with it): u = 0 is the segment's start
    (O, A, Q3 for links 0, 1, 2) and u = 1 its end. For link 2 (index 1) at u = 0 this is
    the exam's da/dq of point A.

    Args:
        p: robot parameters.
        q: (3,) joint positions [rad, m, rad].
        link: 0, 1 or 2.
        u: fraction along the link, in [0, 1].

    Returns:
        (2, 3) Jacobian.
    """
    q1, q2, q3 = (float(x) for x in q)
    c1, s1 = math.cos(q1), math.sin(q1)
    if link == 0:
        s = u * p.l1
        return np.array([[-s * s1, 0.0, 0.0], [s * c1, 0.0, 0.0]])
    if link == 1:
        y = q2 - p.l2 + u * p.l2  # coordinate along link 2 from E1
        return np.array([[-p.l1 * s1 - y * c1, -s1, 0.0], [p.l1 * c1 - y * s1, c1, 0.0]])
    if link == 2:
        w = u * p.l3
        c13, s13 = math.cos(q1 + q3), math.sin(q1 + q3)
        return np.array([
            [-p.l1 * s1 - q2 * c1 - w * s13, -s1, -w * s13],
            [p.l1 * c1 - q2 * s1 + w * c13, c1, w * c13],
        ])
    raise ValueError(f"link must be 0, 1 or 2, got {link}")


def reach(p: RPRParams, q2_range: tuple[float, float] | None = None) -> tuple[float, float]:
    """Radii (r_min, r_max) [m] of the annulus of points P the RPR can reach.

    In the frame turned by q1, p = (l1 + l3 c3, q2 + l3 s3) (the direct kinematics fk):
    P lies on the circle of radius l3 around the point (l1, q2), whose distance from the
    base, rho = sqrt(l1^2 + q2^2), spans [rho_lo, rho_hi] over q2's range ([l1,
    sqrt(l1^2 + l2^2)] for q2 in [0, l2]). That circle covers the distances
    [|rho - l3|, rho + l3], and q1, q3 turn through full circles (their joint ranges), so

        r_max = rho_hi + l3,   r_min = max(0, rho_lo - l3, l3 - rho_hi).

    Args:
        p: RPR parameters (l1, l2, l3).
        q2_range: (lo, hi) of the prismatic joint [m]; default [0, l2].
    """
    lo, hi = q2_range if q2_range is not None else (0.0, p.l2)
    ends = (math.hypot(p.l1, lo), math.hypot(p.l1, hi))
    rho_lo = p.l1 if lo <= 0.0 <= hi else min(ends)
    rho_hi = max(ends)
    return max(0.0, rho_lo - p.l3, p.l3 - rho_hi), rho_hi + p.l3
