"""Exercise 3 laws of a user: law (25) written from the exam, M and c + g from MuJoCo."""

from __future__ import annotations

import math

import mujoco
import numpy as np


class Constrained:
    """Correct: (25) with lambda_d = 0, the cubic on the path length, v = D qdot (E13).

    tau = M (F vdot_d - E Adot qdot) + c + g, F = (-(L c2/dy + L s2/dx), 1/dy), E = (dy, 0).
    """

    f_sign = -1.0  # the corrected F (E11); the printed one has +
    adot_sign = -1.0  # (25) has -M E Adot qdot

    def __init__(self, model, setup):
        p, cfg = setup["params"], setup["controller"]
        self.L = p["L"]
        self.A, self.B = np.array(p["A"], float), np.array(p["B"], float)
        self.dx, self.dy = self.A - self.B
        self.delta = float(np.linalg.norm(self.B - self.A))
        self.T = float(cfg["T"])
        self.M = np.zeros((model.nv, model.nv))
        self.dofs = [int(model.joint(j).dofadr[0]) for j in ("q1", "q2")]

    def reset(self, model, data):
        self.t0 = data.time

    def path(self, t):
        """s_d, sdot_d, sddot_d of the cubic on the path length."""
        r = min(max(t / self.T, 0.0), 1.0)
        if t > self.T:
            return self.delta, 0.0, 0.0
        k = 6.0 * self.delta / self.T
        return self.delta * r * r * (3 - 2 * r), k * r * (1 - r), k * (1 - 2 * r) / self.T

    def vdot_d(self, t):
        """vdot_d = dy qddot2_d, q2_d(s) = arccos(x(s) / L), x(s) = x_A - s dx / Delta."""
        s, sd, sdd = self.path(t)
        x = self.A[0] - s * self.dx / self.delta
        w = math.sqrt(1.0 - (x / self.L) ** 2)
        dx_ds = -self.dx / self.delta
        dq = -dx_ds / (self.L * w)  # dq2/ds
        ddq = -(dx_ds**2) * x / (self.L**3 * w**3)  # d2q2/ds2
        return self.dy * (ddq * sd * sd + dq * sdd)

    def __call__(self, model, data):
        i1, i2 = self.dofs
        q2, w2 = data.qpos[i2], data.qvel[i2]
        L, dx, dy = self.L, self.dx, self.dy
        F = np.array([self.f_sign * (L * math.cos(q2) / dy + L * math.sin(q2) / dx), 1.0 / dy])
        adot_qdot = (L * math.cos(q2) / dx - L * math.sin(q2) / dy) * w2 * w2
        E = np.array([dy, 0.0])
        qdd = F * self.vdot_d(data.time - self.t0) + self.adot_sign * E * adot_qdot
        mujoco.mj_fullM(model, data, self.M)
        idx = [i1, i2]
        return self.M[np.ix_(idx, idx)] @ qdd + data.qfrc_bias[idx]


class PrintedF(Constrained):
    """Wrong: F(q0) = (4.27, 1) as printed, without its minus sign (E11)."""

    f_sign = 1.0


class PrintedVdot(Constrained):
    """Wrong: vdot_d = sddot_d, the path acceleration (E13)."""

    def vdot_d(self, t):
        return self.path(t)[2]


class NoBias(Constrained):
    """Wrong: tau = M qddot_d, without c + g."""

    def __call__(self, model, data):
        idx = self.dofs
        return super().__call__(model, data) - data.qfrc_bias[idx]


class PushesOnTheLine(Constrained):
    """Wrong: (25) plus a steady 0.5 N pushing P across the line (lambda_d != 0)."""

    def __init__(self, model, setup):
        super().__init__(model, setup)
        self.site = model.site("ee").id
        self.jac = np.zeros((3, model.nv))
        n = np.array([self.dy, -self.dx])
        self.normal = n / np.linalg.norm(n)

    def __call__(self, model, data):
        mujoco.mj_jacSite(model, data, self.jac, None, self.site)
        J = self.jac[[0, 2]][:, self.dofs]  # P's (x, y) per (q1, q2)
        return super().__call__(model, data) + J.T @ (0.5 * self.normal)


class FlippedVelocityTerm(Constrained):
    """Wrong: + M E Adot qdot, the sign of (25)'s velocity term flipped."""

    adot_sign = 1.0


class NoBiasRaisesLater(NoBias):
    """Wrong twice: no c + g, and it raises at t = 0.1 s (the run stops, exit 3)."""

    def __call__(self, model, data):
        if data.time - self.t0 >= 0.1:
            raise RuntimeError("a bug of the law at t = 0.1 s")
        return super().__call__(model, data)


class Zero(Constrained):
    """Wrong: no force or torque at all."""

    def __call__(self, model, data):
        return np.zeros(model.nu)
