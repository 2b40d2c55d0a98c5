"""Exercise 2 laws of a user: tau = M u + c + g with M from mj_fullM, in plain numpy."""

from __future__ import annotations

import math

import mujoco
import numpy as np


class Cubic:
    """Correct: the cubic state-to-rest plan, u = (2 qdot0 / T)(t/T - 1), then 0.

    With scale_time, T' = 2 |qdot0_i*| / A_max,i* (the cubic's peak 2|qdot0|/T' at t = 0).
    """

    def __init__(self, model, setup):
        self.cfg = setup["controller"]
        self.M = np.zeros((model.nv, model.nv))

    def motion_time(self, qdot0):
        cfg = self.cfg
        if not cfg.get("scale_time"):
            return float(cfg["T"])
        A = np.array(cfg["A_max"], float)
        i = int(np.argmax(np.abs(qdot0) / A))
        return 2.0 * abs(qdot0[i]) / A[i]

    def reset(self, model, data):
        self.qdot0 = data.qvel.copy()
        self.t0 = data.time
        self.T = self.motion_time(self.qdot0)

    def u(self, t):
        if t >= self.T:
            return np.zeros_like(self.qdot0)
        return 2.0 * self.qdot0 / self.T * (t / self.T - 1.0)

    def bias(self, model, data):
        return data.qfrc_bias.copy()

    def __call__(self, model, data):
        mujoco.mj_fullM(model, data, self.M)
        return self.M @ self.u(data.time - self.t0) + self.bias(model, data)


class Quintic(Cubic):
    """Correct, another design: q = q0 + qdot0 T psi(t/T) with psi' = (1 - s)^3 (1 + 3 s).

    It starts with zero acceleration, u = -12 (qdot0 / T) s (1 - s)^2, and stops at rest at
    T in q0 + 2 T qdot0 / 5 (not the cubic's q0 + T qdot0 / 3): run with design: own.
    """

    def u(self, t):
        if t >= self.T:
            return np.zeros_like(self.qdot0)
        s = t / self.T
        return -12.0 * self.qdot0 / self.T * s * (1.0 - s) ** 2


class PrintedU(Cubic):
    """Wrong: the printed (15), u = (2 qdot0 / T^2)(t/T - 1) (E8)."""

    def u(self, t):
        if t >= self.T:
            return np.zeros_like(self.qdot0)
        return 2.0 * self.qdot0 / self.T**2 * (t / self.T - 1.0)


class PrintedK(Cubic):
    """Wrong: the printed k of (16), T' = k T = sqrt(2 |qdot0_i*| / A_max,i*) (E9)."""

    def motion_time(self, qdot0):
        A = np.array(self.cfg["A_max"], float)
        i = int(np.argmax(np.abs(qdot0) / A))
        return math.sqrt(2.0 * abs(qdot0[i]) / A[i])


class Stretched(Cubic):
    """Wrong: the cubic planned over 1.25 T: the robot is still moving at T."""

    def motion_time(self, qdot0):
        return 1.25 * super().motion_time(qdot0)


class LastJointFaster(Cubic):
    """Wrong: the last joint stops over T/2 (not coordinated; its peak is not on i*)."""

    def u(self, t):
        u = super().u(t)
        T2 = self.T / 2
        u[-1] = 0.0 if t >= T2 else 2.0 * self.qdot0[-1] / T2 * (t / T2 - 1.0)
        return u


class MiddleJointFaster(Cubic):
    """Wrong: the middle joint stops over T/3: it peaks at 1.5 A_max, next to i* = 0."""

    def u(self, t):
        u = super().u(t)
        T3 = self.T / 3
        u[1] = 0.0 if t >= T3 else 2.0 * self.qdot0[1] / T3 * (t / T3 - 1.0)
        return u


class NoGravity(Cubic):
    """Wrong: tau = M u + c, the gravity term g(q) left out."""

    def __init__(self, model, setup):
        super().__init__(model, setup)
        self.scratch = mujoco.MjData(model)
        self.g = np.zeros(model.nv)

    def bias(self, model, data):
        d = self.scratch
        d.qpos[:] = data.qpos
        d.qvel[:] = 0.0
        mujoco.mj_forward(model, d)
        return data.qfrc_bias - d.qfrc_bias  # c = (c + g) - g


class Zero(Cubic):
    """Wrong: no torque at all."""

    def __call__(self, model, data):
        return np.zeros(model.nu)
