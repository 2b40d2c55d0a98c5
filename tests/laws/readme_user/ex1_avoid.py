"""Exercise 1 [ii]: eq. (6), kinetic-energy-minimizing command plus the null-space
gradient of the clearance H_obs of the three links (thin rods) from a circular obstacle.

qdot_r = J_M# v + alpha (I - J_M# J) grad H_obs,  v = pdot_d + kp (p_d - p)

grad H_obs = (da/dq)^T (a - c) / ||a - c||   (eq. (8) without the 1/2),
a = closest point of the closest rod to the obstacle centre c, H = ||a - c|| - r.
"""
import mujoco
import numpy as np


def weighted_pinv(M, J):
    Minv_JT = np.linalg.solve(M, J.T)
    return Minv_JT @ np.linalg.inv(J @ Minv_JT)


def rot(q1):
    c, s = np.cos(q1), np.sin(q1)
    return np.array([[c, -s], [s, c]])


def rods(q, l1, l2, l3):
    """For each link: endpoints (in world) and the derivative of a point
    w(t) = (1-t) w0 + t w1 with respect to q, as functions in the link-1 frame.

    Returns a list of (P0, P1, dP0, dP1), dPk being 2x3 Jacobians in world."""
    q1, q2, q3 = q
    R = rot(q1)
    S = np.array([[0.0, -1.0], [1.0, 0.0]])   # d R / d q1 = R S
    # points in link-1 frame and their partials wrt (q2, q3)
    e3 = np.array([np.cos(q3), np.sin(q3)])
    de3 = np.array([-np.sin(q3), np.cos(q3)])
    pts = [
        # link 1: origin -> (l1, 0)
        ((np.zeros(2), np.zeros(2), np.zeros(2)),
         (np.array([l1, 0.0]), np.zeros(2), np.zeros(2))),
        # link 2: (l1, q2 - l2) -> (l1, q2)
        ((np.array([l1, q2 - l2]), np.array([0.0, 1.0]), np.zeros(2)),
         (np.array([l1, q2]), np.array([0.0, 1.0]), np.zeros(2))),
        # link 3: (l1, q2) -> (l1, q2) + l3 (c3, s3)
        ((np.array([l1, q2]), np.array([0.0, 1.0]), np.zeros(2)),
         (np.array([l1, q2]) + l3 * e3, np.array([0.0, 1.0]), l3 * de3)),
    ]
    out = []
    for (w0, w0_2, w0_3), (w1, w1_2, w1_3) in pts:
        P0, P1 = R @ w0, R @ w1
        dP0 = np.column_stack([R @ S @ w0, R @ w0_2, R @ w0_3])
        dP1 = np.column_stack([R @ S @ w1, R @ w1_2, R @ w1_3])
        out.append((P0, P1, dP0, dP1))
    return out


def clearance(q, l1, l2, l3, c, r):
    """H_obs and its gradient, and the index of the closest link."""
    best = None
    for i, (P0, P1, dP0, dP1) in enumerate(rods(q, l1, l2, l3)):
        d = P1 - P0
        t = np.clip(np.dot(c - P0, d) / np.dot(d, d), 0.0, 1.0)
        a = P0 + t * d
        dist = np.linalg.norm(a - c)
        if best is None or dist < best[0]:
            Ja = (1 - t) * dP0 + t * dP1
            grad = Ja.T @ (a - c) / dist
            best = (dist, grad, i)
    return best[0] - r, best[1], best[2]


class Law:
    def __init__(self, model, setup):
        ctrl = setup["controller"]
        self.kp = float(ctrl.get("kp", 0.0) or 0.0)
        self.alpha = float(ctrl.get("alpha", 1.0))
        self.pdot_d = np.array(setup["task"]["pdot_d"], dtype=float)
        par = setup["params"]
        self.l = (float(par["l1"]), float(par["l2"]), float(par["l3"]))
        obs = setup["obstacle"]
        self.c = np.array(obs["center"], dtype=float)
        self.r = float(obs["radius"])
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self.M = np.zeros((model.nv, model.nv))
        self.jacp = np.zeros((3, model.nv))

    def reset(self, model, data):
        self.p0 = data.site_xpos[self.site][:2].copy()
        self.t0 = data.time

    def __call__(self, model, data):
        mujoco.mj_fullM(model, data, self.M)
        mujoco.mj_jacSite(model, data, self.jacp, None, self.site)
        J = self.jacp[:2, :]
        p = data.site_xpos[self.site][:2]
        t = data.time - self.t0
        v = self.pdot_d + self.kp * (self.p0 + self.pdot_d * t - p)
        JM = weighted_pinv(self.M, J)
        H, grad, _ = clearance(np.array(data.qpos[:3]), *self.l, self.c, self.r)
        n = model.nv
        qdot = JM @ v + self.alpha * (np.eye(n) - JM @ J) @ grad
        return list(qdot)
