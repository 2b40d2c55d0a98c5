"""Exercise 1 [i]: kinetic-energy-minimizing velocity command of the RPR.

qdot_r = M^-1 J^T (J M^-1 J^T)^-1 (pdot_d + kp (p_d - p)),
with p_d(t) = p(0) + pdot_d t.
"""
import mujoco
import numpy as np


def weighted_pinv(M, J):
    """J_M# = M^-1 J^T (J M^-1 J^T)^-1."""
    Minv_JT = np.linalg.solve(M, J.T)          # M^-1 J^T  (n x 2)
    A = J @ Minv_JT                            # J M^-1 J^T (2 x 2)
    return Minv_JT @ np.linalg.inv(A)


class Law:
    def __init__(self, model, setup):
        self.ctrl = setup["controller"]
        self.kp = float(self.ctrl.get("kp", 0.0) or 0.0)
        self.pdot_d = np.array(setup["task"]["pdot_d"], dtype=float)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self.nv = model.nv
        self.M = np.zeros((model.nv, model.nv))
        self.jacp = np.zeros((3, model.nv))

    def reset(self, model, data):
        self.p0 = data.site_xpos[self.site][:2].copy()
        self.t0 = data.time

    def kinematics(self, model, data):
        mujoco.mj_fullM(model, data, self.M)
        mujoco.mj_jacSite(model, data, self.jacp, None, self.site)
        J = self.jacp[:2, :].copy()             # exam plane (x, y)
        p = data.site_xpos[self.site][:2].copy()
        return self.M.copy(), J, p

    def task_velocity(self, data, p):
        t = data.time - self.t0
        p_d = self.p0 + self.pdot_d * t
        return self.pdot_d + self.kp * (p_d - p)

    def __call__(self, model, data):
        M, J, p = self.kinematics(model, data)
        v = self.task_velocity(data, p)
        JM = weighted_pinv(M, J)
        return list(JM @ v)
