"""Exercise 2: state-to-rest in exactly T with tau = M u + c + g.

Cubic in sigma = t/T with q(0) = q0, qdot(0) = qdot0, qdot(T) = 0, qddot(T) = 0.
In real time (the printed (12)-(15) forget the T of d/dt = (1/T) d/dsigma):
    q_d(t)     = q0 + T qdot0 (sigma^3/3 - sigma^2 + sigma)
    qdot_d(t)  = qdot0 (1 - sigma)^2
    qddot_d(t) = (2 qdot0 / T) (sigma - 1)
so q_f = q0 + T qdot0 / 3, qddot_0 = -2 qdot0 / T, and u = 0 for t >= T.

Time scaling: the peak |qddot_i| = 2 |qdot0_i| / T is at t = 0, so with T' = k T
    k = 2 |qdot0_i*| / (A_max_i* T),  i* = argmax_i |qdot0_i| / A_max_i.
"""
import mujoco
import numpy as np


class Law:
    def __init__(self, model, setup):
        ctrl = setup["controller"]
        self.T_plan = float(ctrl["T"])
        self.A_max = ctrl.get("A_max")
        self.scale = bool(ctrl.get("scale_time", False))
        self.nu = model.nu
        self.M = np.zeros((model.nv, model.nv))

    def reset(self, model, data):
        self.t0 = data.time
        self.q0 = data.qpos.copy()
        self.qdot0 = data.qvel.copy()
        T = self.T_plan
        if self.scale and self.A_max is not None:
            A = np.asarray(self.A_max, dtype=float)
            ratios = np.abs(self.qdot0) / A
            i_star = int(np.argmax(ratios))
            k = 2.0 * abs(self.qdot0[i_star]) / (A[i_star] * T)
            T = k * T
        self.T = T

    def __call__(self, model, data):
        t = data.time - self.t0
        if t < self.T:
            u = 2.0 * self.qdot0 / self.T * (t / self.T - 1.0)
        else:
            u = np.zeros(model.nv)
        mujoco.mj_fullM(model, data, self.M)
        tau = self.M @ u + data.qfrc_bias
        return list(tau[: self.nu])
