"""Exercise 2: the cubic state-to-rest plan in exactly T seconds and its closed forms.

With the feedback linearization (10), tau = M(q) u + c(q, qdot) + g(q), the robot obeys
qddot = u, and u(t) is the acceleration of a cubic in normalized time sigma = t/T,

    q_d(sigma) = a sigma^3 + b sigma^2 + c sigma + d,                          (12)

under the boundary conditions (11): q_d(0) = q0, qdot_d(0) = qdot0, qdot_d(T) = 0,
qddot_d(T) = 0. Since d/dt = (1/T) d/dsigma, qdot_d(0) = qdot0 gives c = T qdot0
(errata E5), and then a = T qdot0 / 3, b = -T qdot0, d = q0:

    q_d(t) = q0 + T qdot0 (sigma - sigma^2 + sigma^3 / 3)                     (13, E6)
    q_f = q0 + T qdot0 / 3,    qddot_0 = -2 qdot0 / T                         (14, E7)
    u(t) = (2 qdot0 / T) (t/T - 1) for t in [0, T], 0 after                   (15, E8)

The peak |qddot_i| is reached at t = 0. With bounds |qddot_i| <= A_max_i, the worst joint
is i* = argmax_i |qdot0_i| / A_max_i; the motion replanned over T' = k T from the same
state has peak 2 |qdot0_i| / (k T), so the minimum factor is

    k = 2 |qdot0_i*| / (A_max_i* T),    T' = k T.                            (16, E9)

The printed forms (13)-(16), which lose a factor T, are kept here as separate
``printed_*`` functions for the as-printed scenario. Everything works for any n: the
arguments are arrays of shape (n,). No MuJoCo here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Cubic(NamedTuple):
    """Coefficients of eq. (12) in sigma = t/T, each (n,) [rad]."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray


class PlanSample(NamedTuple):
    """The plan at time(s) t: q_d [rad], qdot_d [rad/s], qddot_d [rad/s^2], (..., n)."""

    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray


def _vec(x: np.ndarray | list[float] | tuple[float, ...]) -> np.ndarray:
    return np.asarray(x, dtype=float)


# --- Corrected forms (errata E5-E9 applied) ------------------------------------------


def cubic_coefficients(q0: np.ndarray, qdot0: np.ndarray, T: float) -> Cubic:
    """Coefficients of (12) under the boundary conditions (11), with c = T qdot0 (E5).

    Args:
        q0: (n,) initial configuration [rad].
        qdot0: (n,) initial velocity [rad/s].
        T: motion time [s].
    """
    q0, v = _vec(q0), _vec(qdot0)
    return Cubic(a=T * v / 3.0, b=-T * v, c=T * v, d=q0.copy())


def plan(q0: np.ndarray, qdot0: np.ndarray, T: float, t: float | np.ndarray) -> PlanSample:
    """The state-to-rest plan (13) at time(s) t [s], held at rest at q_f for t >= T.

    Returns arrays of shape (n,) for a scalar t, (len(t), n) for an array of times.
    """
    q0, v = _vec(q0), _vec(qdot0)
    t_arr = np.asarray(t, dtype=float)
    s = np.clip(t_arr / T, 0.0, 1.0)[..., None]  # (..., 1)
    w = 1.0 - s
    q = q0 + T * v * (s - s**2 + s**3 / 3.0)
    qdot = v * w**2
    qddot = (2.0 * v / T) * (s - 1.0)
    return PlanSample(q=q, qdot=qdot, qddot=qddot)


def final_configuration(q0: np.ndarray, qdot0: np.ndarray, T: float) -> np.ndarray:
    """q_f = q_d(T) = q0 + T qdot0 / 3 [rad], eq. (14) corrected (E7), shape (n,)."""
    return _vec(q0) + T * _vec(qdot0) / 3.0


def initial_acceleration(qdot0: np.ndarray, T: float) -> np.ndarray:
    """qddot_0 = qddot_d(0) = -2 qdot0 / T [rad/s^2], eq. (14) corrected (E7), shape (n,)."""
    return -2.0 * _vec(qdot0) / T


def command(qdot0: np.ndarray, T: float, t: float) -> np.ndarray:
    """u(t) = (2 qdot0 / T)(t/T - 1) for t < T, 0 for t >= T [rad/s^2], eq. (15) (E8)."""
    if t >= T:  # pragma: no mutate (t > T is equivalent: the cubic's u(T) is 0 too)
        return np.zeros_like(_vec(qdot0))
    return (2.0 * _vec(qdot0) / T) * (t / T - 1.0)


def worst_joint(qdot0: np.ndarray, A_max: np.ndarray) -> int:
    """i* = argmax_i |qdot0_i| / A_max_i (0-based index), as printed."""
    return int(np.argmax(np.abs(_vec(qdot0)) / _vec(A_max)))


def peak_accel_ratio(qdot0: np.ndarray, T: float, A_max: np.ndarray) -> float:
    """max_i max_t |qddot_d,i(t)| / A_max_i = max_i 2 |qdot0_i| / (T A_max_i) [-]."""
    return float(np.max(2.0 * np.abs(_vec(qdot0)) / (T * _vec(A_max))))


def time_scale(qdot0: np.ndarray, T: float, A_max: np.ndarray) -> float:
    """Minimum k with all bounds met on the plan over kT: 2|qdot0_i*| / (A_max_i* T) (E9).

    It is > 1 exactly when some joint exceeds its bound over T (the exam's case [iii]);
    a value below 1 would mean the bounds allow a shorter motion.
    """
    i = worst_joint(qdot0, A_max)
    return float(2.0 * abs(float(_vec(qdot0)[i])) / (float(_vec(A_max)[i]) * T))


# --- The printed solution, as printed (it loses a factor T) ---------------------------


def printed_plan_position(q0: np.ndarray, qdot0: np.ndarray, T: float, t: float) -> np.ndarray:
    """Eq. (13) as printed: qdot0/3 s^3 - qdot0 s^2 + qdot0 s + q0 with s = t/T (E6)."""
    s = t / T
    v = _vec(qdot0)
    return v / 3.0 * s**3 - v * s**2 + v * s + _vec(q0)


def printed_plan_velocity(qdot0: np.ndarray, T: float, t: float) -> np.ndarray:
    """d/dt of the printed (13): (qdot0 / T)(1 - t/T)^2; it starts at qdot0 / T (E5)."""
    return _vec(qdot0) / T * (1.0 - t / T) ** 2


def printed_final_configuration(q0: np.ndarray, qdot0: np.ndarray) -> np.ndarray:
    """Eq. (14) as printed: q_f = q0 + qdot0 / 3 (E7)."""
    return _vec(q0) + _vec(qdot0) / 3.0


def printed_initial_acceleration(qdot0: np.ndarray, T: float) -> np.ndarray:
    """Eq. (14) as printed: qddot_0 = -2 qdot0 / T^2 (E7)."""
    return -2.0 * _vec(qdot0) / T**2


def printed_command(qdot0: np.ndarray, T: float, t: float) -> np.ndarray:
    """Eq. (15) as printed: u(t) = (2 qdot0 / T^2)(t/T - 1) for t < T, 0 after (E8)."""
    if t >= T:  # pragma: no mutate (t > T is equivalent: the printed u(T) is 0 too)
        return np.zeros_like(_vec(qdot0))
    return (2.0 * _vec(qdot0) / T**2) * (t / T - 1.0)


def printed_time_scale(qdot0: np.ndarray, T: float, A_max: np.ndarray) -> float:
    """Eq. (16) as printed: k = (1/T) sqrt(2 |qdot0_i*| / A_max_i*) (E9)."""
    i = worst_joint(qdot0, A_max)
    return float(np.sqrt(2.0 * abs(float(_vec(qdot0)[i])) / float(_vec(A_max)[i])) / T)
