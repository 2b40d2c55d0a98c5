"""Closed forms of the 3R arm in the vertical plane (exercise 2's "robot with n joints").

The plane is the world's x-z plane, with z up and gravity g0 along -z; joint axes are
-y, so q_i > 0 turns link i from +x towards +z and q = 0 is the arm stretched
horizontally. Links are uniform thin rods: centre of mass at d_i = l_i / 2 from joint i,
barycentric inertia I_i = m_i l_i^2 / 12 about the plane normal. Absolute link angles
are th1 = q1, th2 = q1 + q2, th3 = q1 + q2 + q3; planar points are (x, z).

Dynamic model, as eq. (1) of the exam: M(q) qddot + c(q, qdot) + g(q) = tau, with M from
the kinetic energy, c from the Christoffel symbols of M and g = (dU/dq)^T.
No MuJoCo here: tests compare these forms with MuJoCo's.
"""

from __future__ import annotations

import math

import numpy as np

from sim.params import Planar3RParams


def _angles(q: np.ndarray) -> tuple[float, float, float]:
    """Absolute link angles (th1, th2, th3) [rad]."""
    q1, q2, q3 = (float(v) for v in q)
    return q1, q1 + q2, q1 + q2 + q3


def joint_positions(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """Planar (x, z) positions [m] of joints 1, 2, 3 and the end effector, shape (4, 2)."""
    l1, l2, l3 = p.l
    a1, a2, a3 = _angles(q)
    j2 = (l1 * math.cos(a1), l1 * math.sin(a1))
    j3 = (j2[0] + l2 * math.cos(a2), j2[1] + l2 * math.sin(a2))
    ee = (j3[0] + l3 * math.cos(a3), j3[1] + l3 * math.sin(a3))
    return np.array([(0.0, 0.0), j2, j3, ee])


def fk(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """End-effector position p = f(q) = (x, z) [m], shape (2,)."""
    return joint_positions(p, q)[3]


def com_positions(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """Planar (x, z) positions [m] of the three link centres of mass, shape (3, 2)."""
    joints = joint_positions(p, q)
    return 0.5 * (joints[:3] + joints[1:])


def jacobian(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """Analytic Jacobian J = df/dq of the end effector (x, z), shape (2, 3) [m/rad]."""
    l1, l2, l3 = p.l
    a1, a2, a3 = _angles(q)
    x3, z3 = l3 * math.cos(a3), l3 * math.sin(a3)
    x2, z2 = x3 + l2 * math.cos(a2), z3 + l2 * math.sin(a2)
    x1, z1 = x2 + l1 * math.cos(a1), z2 + l1 * math.sin(a1)
    return np.array([[-z1, -z2, -z3], [x1, x2, x3]])


def _inertia_terms(p: Planar3RParams) -> tuple[float, ...]:
    """Coefficients of M(q): (K11, K22, K33, a2, a3, a23) [kg m^2].

    M(q) has constant parts K11, K22, K33 and terms in a2 c2, a3 c3, a23 c23, where
    a2 = (m2 d2 + m3 l2) l1, a3 = m3 d3 l2, a23 = m3 d3 l1.
    """
    l1, l2, l3 = p.l
    m1, m2, m3 = p.m
    d1, d2, d3 = l1 / 2, l2 / 2, l3 / 2
    i1, i2, i3 = m1 * l1**2 / 12, m2 * l2**2 / 12, m3 * l3**2 / 12
    k33 = i3 + m3 * d3**2
    k22 = i2 + m2 * d2**2 + m3 * l2**2 + k33
    k11 = i1 + m1 * d1**2 + (m2 + m3) * l1**2 + k22
    a2 = (m2 * d2 + m3 * l2) * l1
    a3 = m3 * d3 * l2
    a23 = m3 * d3 * l1
    return k11, k22, k33, a2, a3, a23


def inertia(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """Inertia matrix M(q) [kg m^2], shape (3, 3), symmetric positive definite.

    m11 = K11 + 2 a2 c2 + 2 a3 c3 + 2 a23 c23,  m12 = K22 + a2 c2 + 2 a3 c3 + a23 c23,
    m13 = K33 + a3 c3 + a23 c23,  m22 = K22 + 2 a3 c3,  m23 = K33 + a3 c3,  m33 = K33.
    """
    k11, k22, k33, a2, a3, a23 = _inertia_terms(p)
    _, q2, q3 = (float(v) for v in q)
    c2, c3, c23 = math.cos(q2), math.cos(q3), math.cos(q2 + q3)
    m11 = k11 + 2 * a2 * c2 + 2 * a3 * c3 + 2 * a23 * c23
    m12 = k22 + a2 * c2 + 2 * a3 * c3 + a23 * c23
    m13 = k33 + a3 * c3 + a23 * c23
    m22 = k22 + 2 * a3 * c3
    m23 = k33 + a3 * c3
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, k33]])


def inertia_derivatives(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """dM/dq_k, shape (3, 3, 3), index [k, i, j]; dM/dq1 = 0 (M depends on q2, q3)."""
    _, _, _, a2, a3, a23 = _inertia_terms(p)
    _, q2, q3 = (float(v) for v in q)
    s2, s3, s23 = math.sin(q2), math.sin(q3), math.sin(q2 + q3)
    out = np.zeros((3, 3, 3))
    # d/dq2: only c2 and c23 depend on q2.
    out[1] = [[-2 * a2 * s2 - 2 * a23 * s23, -a2 * s2 - a23 * s23, -a23 * s23],
              [-a2 * s2 - a23 * s23, 0.0, 0.0],
              [-a23 * s23, 0.0, 0.0]]
    # d/dq3: c3 and c23 depend on q3.
    out[2] = [[-2 * a3 * s3 - 2 * a23 * s23, -2 * a3 * s3 - a23 * s23, -a3 * s3 - a23 * s23],
              [-2 * a3 * s3 - a23 * s23, -2 * a3 * s3, -a3 * s3],
              [-a3 * s3 - a23 * s23, -a3 * s3, 0.0]]
    return out


def coriolis(p: Planar3RParams, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Coriolis and centrifugal vector c(q, qdot) [N m], shape (3,).

    c_i = sum_jk Gamma_ijk qdot_j qdot_k with the Christoffel symbols
    Gamma_ijk = (dm_ij/dq_k + dm_ik/dq_j - dm_jk/dq_i) / 2, i.e.
    c = sum_k (dM/dq_k qdot) qdot_k - (1/2) (qdot^T dM/dq_i qdot)_i.
    """
    dM = inertia_derivatives(p, q)  # (3, 3, 3) [k, i, j]
    v = np.asarray(qdot, dtype=float)  # (3,)
    first = np.einsum("kij,j,k->i", dM, v, v)
    second = 0.5 * np.einsum("ijk,j,k->i", dM, v, v)
    return first - second


def gravity(p: Planar3RParams, q: np.ndarray) -> np.ndarray:
    """Gravity vector g(q) = (dU/dq)^T [N m], shape (3,), U = g0 sum_i m_i z_ci.

    g3 = g0 m3 d3 c123,  g2 = g3 + g0 (m2 d2 + m3 l2) c12,
    g1 = g2 + g0 (m1 d1 + (m2 + m3) l1) c1.
    """
    l1, l2, l3 = p.l
    m1, m2, m3 = p.m
    a1, a2, a3 = _angles(q)
    g3 = p.g0 * m3 * (l3 / 2) * math.cos(a3)
    g2 = g3 + p.g0 * (m2 * l2 / 2 + m3 * l2) * math.cos(a2)
    g1 = g2 + p.g0 * (m1 * l1 / 2 + (m2 + m3) * l1) * math.cos(a1)
    return np.array([g1, g2, g3])


def potential_energy(p: Planar3RParams, q: np.ndarray) -> float:
    """U(q) = g0 sum_i m_i z_ci [J], zero with the arm horizontal."""
    z = com_positions(p, q)[:, 1]
    return float(p.g0 * np.dot(p.m, z))


def kinetic_energy(p: Planar3RParams, q: np.ndarray, qdot: np.ndarray) -> float:
    """T = qdot^T M(q) qdot / 2 [J]."""
    v = np.asarray(qdot, dtype=float)
    return float(0.5 * v @ inertia(p, q) @ v)
