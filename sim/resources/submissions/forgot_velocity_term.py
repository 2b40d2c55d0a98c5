"""Exercise 3, a student's law with a mistake: the velocity term Jdot qdot is left out.

The law of correct.py with qddot_d = J^-1 u sddot_d: once the robot moves, the
commanded acceleration no longer keeps P on the line, and the constraint must push.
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
        ax, ay = self.u[0] * sddot, self.u[1] * sddot  # missing: - Jdot qdot
        self.qddot[self.dofs[0]] = (c * ax + s * ay) / s
        self.qddot[self.dofs[1]] = -ax / (self.L * s)
        mujoco.mj_mulM(model, data, self.Mqddot, self.qddot)
        return (self.Mqddot + data.qfrc_bias)[self.dofs]
