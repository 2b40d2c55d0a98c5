"""Exercise 3, a student's law: inverse dynamics of the free robot along the path cubic.

P = (L cos q2, q1 + L sin q2) follows s_d(t) = Delta (3 r^2 - 2 r^3), r = t / T, on the
line from A to B (unit vector u). The joint acceleration that moves P so, asking the
constraint for no force, is qddot_d = J^-1 (u sddot_d - Jdot qdot); then
tau = M qddot_d + c + g, with M (mj_mulM) and c + g (qfrc_bias) from MuJoCo. After T,
sddot_d = 0 holds P at B.
"""

import math

import mujoco
import numpy as np


class Law:
    """The law of this file's docstring (the sim.law contract)."""

    def __init__(self, model, setup):
        p = setup["params"]
        self.L = p["L"]
        (xa, ya), (xb, yb) = p["A"], p["B"]
        self.delta = math.hypot(xb - xa, yb - ya)
        self.u = ((xb - xa) / self.delta, (yb - ya) / self.delta)
        self.T = setup["controller"]["T"]
        self.q2 = model.joint("q2").qposadr[0]
        self.dofs = [model.joint("q1").dofadr[0], model.joint("q2").dofadr[0]]
        self.qddot = np.zeros(model.nv)
        self.Mqddot = np.zeros(model.nv)

    def reset(self, model, data):
        """Nothing to capture: the plan starts at t = 0."""

    def __call__(self, model, data):
        """(f1, tau2) at this state."""
        t, T = data.time, self.T
        sddot = self.delta * (6.0 - 12.0 * t / T) / T**2 if t < T else 0.0
        c, s = math.cos(data.qpos[self.q2]), math.sin(data.qpos[self.q2])
        w2 = data.qvel[self.dofs[1]]
        # a = u sddot - Jdot qdot, with Jdot qdot = -L qdot2^2 (cos q2, sin q2)
        ax = self.u[0] * sddot + self.L * w2 * w2 * c
        ay = self.u[1] * sddot + self.L * w2 * w2 * s
        # J = [[0, -L s], [1, L c]]: J^-1 a
        self.qddot[self.dofs[0]] = (c * ax + s * ay) / s
        self.qddot[self.dofs[1]] = -ax / (self.L * s)
        mujoco.mj_mulM(model, data, self.Mqddot, self.qddot)
        return (self.Mqddot + data.qfrc_bias)[self.dofs]
