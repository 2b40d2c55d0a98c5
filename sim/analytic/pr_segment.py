"""Exercise 3: the PR robot with its end effector held on the line through A and B.

The exam's closed forms, eq. (17)-(26), with errata E10-E13 applied, in the exam's
coordinates (x, y), y vertical (the world's x, z in mjcf/pr_segment.xml). No MuJoCo
here: the tests compare every function with MuJoCo and with finite differences.

Free robot, eq. (17): ``M(q) qddot + c(q, qdot) + g(q) = tau`` with
``p = f(q) = (L c2, q1 + L s2)``. Constrained robot: ``h(q) = 0`` of eq. (19), whose
Jacobian ``A(q)`` (20) gives ``M qddot + c + g = tau + A^T lambda``. With the constant
row ``D`` (21), ``[A; D]^-1 = [E F(q)]``, the pseudo-velocity ``v = D qdot`` and
``qdot = F(q) v`` (22), the reduced dynamics is (23) and the multiplier (24).

Units: [m], [rad], [kg], [kg m^2], [N], [N m], [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class PRSegment:
    """The PR robot and the line AB, with the exam's symbols.

    Attributes:
        L: link 2 length, joint 2 to P [m].
        d2: joint 2 to the link 2 centre of mass [m].
        m1: carriage mass [kg].
        m2: link 2 mass [kg].
        I2: link 2 barycentric inertia [kg m^2].
        g0: gravity [m/s^2].
        A: segment start (x, y) [m].
        B: segment end (x, y) [m].
    """

    L: float
    d2: float
    m1: float
    m2: float
    I2: float
    g0: float
    A: tuple[float, float]
    B: tuple[float, float]

    @classmethod
    def from_params(cls, p: Any) -> PRSegment:
        """Build from sim.params.PRSegmentParams (or anything with the same fields)."""
        return cls(L=p.L, d2=p.d2, m1=p.m1, m2=p.m2, I2=p.I2, g0=p.g0,
                   A=(float(p.A[0]), float(p.A[1])), B=(float(p.B[0]), float(p.B[1])))

    # --- the segment ------------------------------------------------------------

    @property
    def dx(self) -> float:
        """x_A - x_B [m] (a denominator of (18): nonzero)."""
        return self.A[0] - self.B[0]

    @property
    def dy(self) -> float:
        """y_A - y_B [m] (a denominator of (18): nonzero)."""
        return self.A[1] - self.B[1]

    @property
    def delta(self) -> float:
        """Path length Delta = |p_B - p_A| [m]."""
        return math.hypot(self.dx, self.dy)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector (p_B - p_A) / Delta along the path (2,)."""
        return np.array([-self.dx, -self.dy]) / self.delta

    @property
    def grad_k(self) -> np.ndarray:
        """Gradient of k(p) in (18), (2,): normal to the line, A(q) = grad_k^T J(q)."""
        return np.array([-1.0 / self.dx, 1.0 / self.dy])

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of the line, grad_k / |grad_k| (2,)."""
        g = self.grad_k
        return g / math.hypot(g[0], g[1])

    def k(self, p: np.ndarray) -> float:
        """Line function of (18), zero iff P is on the line through A and B [-]."""
        return (p[1] - self.B[1]) / self.dy - (p[0] - self.B[0]) / self.dx

    def line_distance(self, p: np.ndarray) -> float:
        """Signed distance of p from the line, along ``normal`` [m]."""
        return float(self.normal @ (np.asarray(p, float) - np.asarray(self.B)))

    # --- free robot, eq. (17) -------------------------------------------------------

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Direct kinematics p = f(q) = (L c2, q1 + L s2) (2,) [m]."""
        return np.array([self.L * math.cos(q[1]), q[0] + self.L * math.sin(q[1])])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) = df/dq (2, 2)."""
        s2, c2 = math.sin(q[1]), math.cos(q[1])
        return np.array([[0.0, -self.L * s2], [1.0, self.L * c2]])

    def inertia(self, q: np.ndarray) -> np.ndarray:
        """M(q) of (17) (2, 2) [kg, kg m, kg m^2]."""
        m12 = self.m2 * self.d2 * math.cos(q[1])
        return np.array([[self.m1 + self.m2, m12], [m12, self.I2 + self.m2 * self.d2**2]])

    def coriolis(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """c(q, qdot) = (-m2 d2 s2 qdot2^2, 0) (2,) [N, N m]."""
        return np.array([-self.m2 * self.d2 * math.sin(q[1]) * qdot[1] ** 2, 0.0])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) = (g0 (m1 + m2), g0 m2 d2 c2) (2,), from U2 = m2 g0 (q1 + d2 s2) (E10)."""
        return np.array([self.g0 * (self.m1 + self.m2),
                         self.g0 * self.m2 * self.d2 * math.cos(q[1])])

    # --- the constraint, eq. (19)-(22) ----------------------------------------------

    def h(self, q: np.ndarray) -> float:
        """Constraint of (19), the line function at P: k(f(q)) [-]."""
        return self.k(self.fk(q))

    def A_of(self, q: np.ndarray) -> np.ndarray:
        """A(q) = dh/dq (2,), eq. (20)."""
        s2, c2 = math.sin(q[1]), math.cos(q[1])
        return np.array([1.0 / self.dy, self.L * c2 / self.dy + self.L * s2 / self.dx])

    def A_dot(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Time derivative of A(q) along qdot (2,)."""
        s2, c2 = math.sin(q[1]), math.cos(q[1])
        return np.array([0.0, (self.L * c2 / self.dx - self.L * s2 / self.dy) * qdot[1]])

    @property
    def D(self) -> np.ndarray:
        """The constant row D = (0, y_A - y_B) of (21) (2,); det [A; D] = 1."""
        return np.array([0.0, self.dy])

    @property
    def E(self) -> np.ndarray:
        """First column of [A; D]^-1 (2,): A E = 1, D E = 0."""
        return np.array([self.dy, 0.0])

    def F(self, q: np.ndarray) -> np.ndarray:
        """Second column of [A; D]^-1 (2,): A F = 0, D F = 1, qdot = F v (22) (E11 sign)."""
        a2 = self.A_of(q)[1]
        return np.array([-a2, 1.0 / self.dy])

    def F_as_printed(self, q: np.ndarray) -> np.ndarray:
        """F(q) with the sign of the printed number F(q0) = (4.27, 1) (E11); A F != 0."""
        return np.array([self.A_of(q)[1], 1.0 / self.dy])

    # --- reduced dynamics (23) and multiplier (24) ------------------------------

    def qddot(self, q: np.ndarray, qdot: np.ndarray, vdot: float) -> np.ndarray:
        """Joint acceleration on the constraint: qddot = F vdot - E Adot qdot (2,)."""
        return self.F(q) * vdot - self.E * float(self.A_dot(q, qdot) @ qdot)

    def reduced_vdot(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray) -> float:
        """Eq. (23) solved for vdot [m/s^2 up to the scale of D].

        (F^T M F) vdot = F^T (tau - c - g) + F^T M E Adot F v, with v = D qdot.
        """
        M, F, E = self.inertia(q), self.F(q), self.E
        n = self.coriolis(q, qdot) + self.gravity(q)
        v = float(self.D @ qdot)
        adot_f = float(self.A_dot(q, qdot) @ F)
        rhs = F @ (np.asarray(tau, float) - n) + (F @ M @ E) * adot_f * v
        return float(rhs / (F @ M @ F))

    def multiplier(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray,
                   vdot: float | None = None) -> float:
        """Eq. (24): lambda = (E^T M F) vdot - (E^T M E Adot F) v + E^T (c + g - tau).

        Args:
            q: joint positions (2,).
            qdot: joint velocities on the constraint (2,).
            tau: joint forces (2,) [N, N m].
            vdot: pseudo-acceleration; None: the one of (23) under ``tau``.

        Returns:
            lambda, the multiplier of A^T lambda in M qddot + c + g = tau + A^T lambda.
        """
        if vdot is None:
            vdot = self.reduced_vdot(q, qdot, tau)
        M, F, E = self.inertia(q), self.F(q), self.E
        n = self.coriolis(q, qdot) + self.gravity(q)
        v = float(self.D @ qdot)
        adot_f = float(self.A_dot(q, qdot) @ F)
        return float((E @ M @ F) * vdot - (E @ M @ E) * adot_f * v
                     + E @ (n - np.asarray(tau, float)))

    def normal_force(self, lam: float) -> float:
        """The physical force at P along ``normal`` [N] of the multiplier ``lam``.

        A^T lambda = J^T (grad_k lambda): the line pushes P with grad_k lambda.
        """
        g = self.grad_k
        return float(lam * math.hypot(g[0], g[1]))

    # --- inverse kinematics and the law (25) ---------------------------------------

    def ik(self, p: np.ndarray) -> np.ndarray:
        """Inverse kinematics: q with f(q) = p on the branch q2 = +arccos(x / L) (2,).

        q1 = y - L sin q2 (the printed q0 drops the factor L, harmless at L = 1).

        Raises:
            ValueError: |x| > L (out of reach).
        """
        u = p[0] / self.L
        if not -1.0 <= u <= 1.0:
            raise ValueError(f"expected |x| <= L = {self.L:g}, got x = {p[0]:g}")
        q2 = math.acos(u)
        return np.array([p[1] - self.L * math.sin(q2), q2])

    def q_on_line(self, q2: float) -> np.ndarray:
        """The configuration on the line with joint 2 at ``q2`` (2,): q1 from h(q) = 0."""
        x = self.L * math.cos(q2)
        y = self.B[1] + self.dy * (x - self.B[0]) / self.dx
        return np.array([y - self.L * math.sin(q2), q2])

    def tau(self, q: np.ndarray, qdot: np.ndarray, vdot_d: float) -> np.ndarray:
        """Law (25) with lambda_d = 0: tau = M F vdot_d + c + g - M E Adot qdot (2,)."""
        return self.inertia(q) @ self.qddot(q, qdot, vdot_d) + self.coriolis(q, qdot) \
            + self.gravity(q)


# --- timing laws on the segment ------------------------------------------------------


def cubic(t: float, T: float) -> tuple[float, float, float]:
    """Rest-to-rest cubic sigma = 3 (t/T)^2 - 2 (t/T)^3 and its two time derivatives.

    Held at 0 before t = 0 and at 1 after t = T.
    """
    if t < 0.0:
        return 0.0, 0.0, 0.0
    # At t = T the acceleration jumps; t >= T (the right limit, 0) is as correct.
    if t > T:  # pragma: no mutate
        return 1.0, 0.0, 0.0
    r = t / T
    return r * r * (3.0 - 2.0 * r), 6.0 * r * (1.0 - r) / T, 6.0 * (1.0 - 2.0 * r) / (T * T)


class PathCubic:
    """Cubic on the path length: s_d(t) = Delta sigma(t), p_d = p_A + s (p_B - p_A) / Delta.

    q2(s) = arccos(x_d(s) / L) on the branch of the inverse kinematics, and the
    consistent pseudo-velocity v_d = D qdot_d = (y_A - y_B) (dq2/ds) sdot_d (E13).

    Args:
        robot: the analytic model.
        T: motion time [s].
    """

    def __init__(self, robot: PRSegment, T: float):
        self.robot = robot
        self.T = float(T)
        self._delta = robot.delta
        self._xa = robot.A[0]
        self._dy = robot.dy
        self._L = robot.L
        self._up = -robot.dx / (robot.delta * robot.L)  # d(x/L)/ds [1/m]
        self._u0 = robot.A[0] / robot.L  # x_A / L

    def s(self, t: float) -> tuple[float, float, float]:
        """Path length s_d and its two time derivatives at ``t`` [m, m/s, m/s^2]."""
        sig, sig1, sig2 = cubic(t, self.T)
        return self._delta * sig, self._delta * sig1, self._delta * sig2

    def q2(self, t: float) -> tuple[float, float, float]:
        """q2_d and its two time derivatives [rad, rad/s, rad/s^2]."""
        s, sd, sdd = self.s(t)
        u = self._xa / self._L + self._up * s
        w = math.sqrt(1.0 - u * u)
        dq = -self._up / w  # dq2/ds [rad/m]
        ddq = -self._up * self._up * u / (w * w * w)  # d2q2/ds2 [rad/m^2]
        return math.acos(u), dq * sd, ddq * sd * sd + dq * sdd

    def v_d(self, t: float) -> float:
        """Pseudo-velocity v_d = D qdot_d (E13)."""
        return self._dy * self.q2(t)[1]

    def vdot_d(self, t: float) -> float:
        """Pseudo-acceleration vdot_d = (y_A - y_B) qddot2_d (E13).

        Called at every control step: scalar math only, no call to ``s`` or ``cubic``.
        """
        T = self.T
        # At t = T the acceleration jumps; t >= T (the right limit, 0) is as correct.
        if t < 0.0 or t > T:  # pragma: no mutate
            return 0.0
        r = t / T
        k = 6.0 * self._delta / T  # Delta 6 / T [m/s]
        sd = k * r * (1.0 - r)  # sdot_d [m/s]
        sdd = k * (1.0 - 2.0 * r) / T  # sddot_d [m/s^2]
        up = self._up
        u = self._u0 + up * self._delta * r * r * (3.0 - 2.0 * r)  # x_d / L
        w2 = 1.0 - u * u
        w = math.sqrt(w2)
        # qddot2 = q2'' sdot^2 + q2' sddot, q2' = -up / w, q2'' = -up^2 u / w^3.
        return self._dy * (-up * up * u / (w2 * w) * sd * sd - up / w * sdd)

    def sddot(self, t: float) -> float:
        """Path acceleration sddot_d [m/s^2]: the printed vdot_d (E13)."""
        return self._delta * cubic(t, self.T)[2]


class Q2Cubic:
    """Cubic on the pseudo-coordinate: q2_d(t) = q2_A + (q2_B - q2_A) sigma(t).

    Args:
        robot: the analytic model.
        T: motion time [s].
    """

    def __init__(self, robot: PRSegment, T: float):
        self.robot = robot
        self.T = float(T)
        self._q2a = robot.ik(np.asarray(robot.A))[1]
        self._dq2 = robot.ik(np.asarray(robot.B))[1] - self._q2a
        self._dy = robot.dy
        self._k = robot.delta * robot.L / robot.dx  # ds / d(-cos q2) [m]
        self._xa_over_L = robot.A[0] / robot.L

    def q2(self, t: float) -> tuple[float, float, float]:
        """q2_d and its two time derivatives [rad, rad/s, rad/s^2]."""
        sig, sig1, sig2 = cubic(t, self.T)
        return self._q2a + self._dq2 * sig, self._dq2 * sig1, self._dq2 * sig2

    def v_d(self, t: float) -> float:
        """Pseudo-velocity v_d = (y_A - y_B) qdot2_d."""
        return self._dy * self._dq2 * cubic(t, self.T)[1]

    def vdot_d(self, t: float) -> float:
        """Pseudo-acceleration vdot_d = (y_A - y_B) qddot2_d (scalar math only)."""
        T = self.T
        # At t = T the acceleration jumps; t >= T (the right limit, 0) is as correct.
        if t < 0.0 or t > T:  # pragma: no mutate
            return 0.0
        return self._dy * self._dq2 * 6.0 * (1.0 - 2.0 * t / T) / (T * T)

    def s(self, t: float) -> tuple[float, float, float]:
        """Path length of P from A and its two time derivatives [m, m/s, m/s^2].

        On the line, s = Delta (x_A - L c2) / (x_A - x_B).
        """
        q2, w, a = self.q2(t)
        s2, c2 = math.sin(q2), math.cos(q2)
        return self._k * (self._xa_over_L - c2), self._k * s2 * w, self._k * (c2 * w * w + s2 * a)

    def sddot(self, t: float) -> float:
        """P's acceleration along the path [m/s^2]."""
        return self.s(t)[2]


class TimingLaw(Protocol):
    """What the controller and the checks use of a timing law on the segment."""

    T: float

    def q2(self, t: float) -> tuple[float, float, float]:
        """q2_d and its two time derivatives."""

    def v_d(self, t: float) -> float:
        """Pseudo-velocity v_d = D qdot_d."""

    def vdot_d(self, t: float) -> float:
        """Pseudo-acceleration vdot_d."""

    def s(self, t: float) -> tuple[float, float, float]:
        """Path length of P from A and its two time derivatives."""

    def sddot(self, t: float) -> float:
        """P's acceleration along the path."""


TIMING_LAWS: dict[str, type[PathCubic] | type[Q2Cubic]] = {
    "path_cubic": PathCubic, "q2_cubic": Q2Cubic}
