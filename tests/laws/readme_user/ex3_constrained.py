"""Exercise 3: constrained inverse dynamics of the PR robot on segment AB, eq. (25)
with zero constraint force:

    tau = M F vdot_d + c + g - M E Adot qdot

Constraint h(q) = (q1 + L s2 - yB)/(yA - yB) - (L c2 - xB)/(xA - xB) = 0,
A = [1/dy, a2], a2 = L c2/dy + L s2/dx, D = [0, dy]   (dx = xA - xB, dy = yA - yB)
[A; D]^-1 = [E F],  E = (dy, 0),  F = (-a2, 1/dy)     (A F = 0, D F = 1)
Adot = [0, (L c2/dx - L s2/dy) q2dot]
v = D qdot = dy q2dot, so vdot_d = dy q2ddot_d.

Timing:
- path_cubic: s(t) = Delta (3 sigma^2 - 2 sigma^3) on the path length,
  p_x(s) = xA + s (xB - xA)/Delta = L cos q2  ->  q2(s) = arccos(p_x(s)/L),
  q2ddot_d = q2''(s) sdot^2 + q2'(s) sddot.
- q2_cubic: q2_d(t) = q2A + (q2B - q2A)(3 sigma^2 - 2 sigma^3).
"""
import mujoco
import numpy as np


class Law:
    def __init__(self, model, setup):
        par = setup["params"]
        ctrl = setup["controller"]
        self.L = float(par["L"])
        self.A_pt = np.array(par["A"], dtype=float)
        self.B_pt = np.array(par["B"], dtype=float)
        self.T = float(ctrl["T"])
        self.timing = ctrl.get("timing", "path_cubic") or "path_cubic"
        self.dx = self.A_pt[0] - self.B_pt[0]
        self.dy = self.A_pt[1] - self.B_pt[1]
        self.Delta = float(np.linalg.norm(self.B_pt - self.A_pt))
        self.q2A = np.arccos(self.A_pt[0] / self.L)
        self.q2B = np.arccos(self.B_pt[0] / self.L)
        self.M = np.zeros((model.nv, model.nv))

    def reset(self, model, data):
        self.t0 = data.time

    def q2ddot_desired(self, t):
        T = self.T
        if t >= T:
            return 0.0
        sig = t / T
        prof = 3 * sig**2 - 2 * sig**3
        dprof = (6 * sig - 6 * sig**2) / T
        ddprof = (6 - 12 * sig) / T**2
        if self.timing == "q2_cubic":
            return (self.q2B - self.q2A) * ddprof
        # cubic on the path length s
        s, sd, sdd = self.Delta * prof, self.Delta * dprof, self.Delta * ddprof
        k = (self.B_pt[0] - self.A_pt[0]) / self.Delta     # dp_x/ds
        x = (self.A_pt[0] + k * s) / self.L                 # cos q2
        # q2 = arccos(x): dq2/dx = -1/sqrt(1-x^2), d2q2/dx2 = -x/(1-x^2)^1.5
        dq2_dx = -1.0 / np.sqrt(1 - x * x)
        d2q2_dx2 = -x / (1 - x * x) ** 1.5
        dx_ds = k / self.L
        dq2_ds = dq2_dx * dx_ds
        d2q2_ds2 = d2q2_dx2 * dx_ds**2
        return d2q2_ds2 * sd**2 + dq2_ds * sdd

    def __call__(self, model, data):
        t = data.time - self.t0
        q2 = data.qpos[1]
        q2dot = data.qvel[1]
        qdot = np.array(data.qvel[:2])
        L, dx, dy = self.L, self.dx, self.dy
        c2, s2 = np.cos(q2), np.sin(q2)
        a2 = L * c2 / dy + L * s2 / dx
        E = np.array([dy, 0.0])
        F = np.array([-a2, 1.0 / dy])
        Adot = np.array([0.0, (L * c2 / dx - L * s2 / dy) * q2dot])
        vdot_d = dy * self.q2ddot_desired(t)
        mujoco.mj_fullM(model, data, self.M)
        M = self.M[:2, :2]            # robot block (the guide s is not the robot's)
        cg = np.array(data.qfrc_bias[:2])
        tau = M @ (F * vdot_d - E * (Adot @ qdot)) + cg
        return list(tau)
