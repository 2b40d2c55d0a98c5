"""Exercise 1 laws of a user: q'_r from MuJoCo's M and J, in plain numpy."""

from __future__ import annotations

import mujoco
import numpy as np

LINKS = ("link1_geom", "link2_geom", "link3_geom")


class _Task:
    """What every exercise 1 law needs: the task velocity v and MuJoCo's J, M."""

    def __init__(self, model, setup):
        self.pdot_d = np.array(setup["task"]["pdot_d"], float)
        self.kp = float(setup["controller"]["kp"])
        self.alpha = float(setup["controller"].get("alpha", 0.0))
        self.site = model.site("ee").id
        self.jac = np.zeros((3, model.nv))
        self.M = np.zeros((model.nv, model.nv))
        ob = setup.get("obstacle") or {}
        self.center = np.array(ob.get("center", (0.0, 0.0)), float)
        self.radius = float(ob.get("radius", 0.0))
        self.fd_step = float(setup["controller"].get("fd_step", 1e-4))
        self.scratch = mujoco.MjData(model)
        self.geoms = [model.geom(g).id for g in LINKS]

    def reset(self, model, data):
        self.p0 = data.site_xpos[self.site, :2].copy()
        self.t0 = data.time

    def task(self, model, data):
        """(v, J (2, n), M (n, n)) at the current state."""
        t = data.time - self.t0
        p = data.site_xpos[self.site, :2]
        v = self.pdot_d + self.kp * (self.p0 + self.pdot_d * t - p)
        mujoco.mj_jacSite(model, data, self.jac, None, self.site)
        mujoco.mj_fullM(model, data, self.M)
        return v, self.jac[:2].copy(), self.M.copy()

    def clearance(self, model, q):
        """H_obs of the link capsules' axes at q, from MuJoCo's kinematics [m]."""
        d = self.scratch
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        best = np.inf
        for g in self.geoms:
            c = d.geom_xpos[g, :2]
            z = d.geom_xmat[g].reshape(3, 3)[:2, 2]
            h = model.geom_size[g, 1]
            s = np.clip((self.center - c) @ z, -h, h)
            best = min(best, float(np.linalg.norm(c + s * z - self.center)))
        return best - self.radius

    def gradient(self, model, q):
        """grad H_obs by central differences of the scenario's step ``fd_step``."""
        step = self.fd_step
        out = np.zeros(len(q))
        for i in range(len(q)):
            e = np.zeros(len(q))
            e[i] = step
            out[i] = (self.clearance(model, q + e) - self.clearance(model, q - e)) / (2 * step)
        return out


def weighted_pinv(M, J):
    """J_M# = M^-1 J^T (J M^-1 J^T)^-1 with np.linalg.inv."""
    Minv = np.linalg.inv(M)
    return Minv @ J.T @ np.linalg.inv(J @ Minv @ J.T)


class MinEnergy(_Task):
    """Correct [i]: J_M# v, M inverted by numpy (not mj_solveM)."""

    def __call__(self, model, data):
        v, J, M = self.task(model, data)
        return weighted_pinv(M, J) @ v


class Avoid(_Task):
    """Correct [ii], eq. (6), grad H_obs by central differences (the scenario's fd_step)."""

    half = 1.0

    def __call__(self, model, data):
        v, J, M = self.task(model, data)
        JM = weighted_pinv(M, J)
        grad = self.half * self.gradient(model, data.qpos.copy())
        return JM @ v + self.alpha * (np.eye(len(grad)) - JM @ J) @ grad


class PlainPseudoinverse(_Task):
    """Wrong [i]: the unweighted pseudoinverse J# v (the task is met, the energy is not least)."""

    def __call__(self, model, data):
        v, J, _ = self.task(model, data)
        return np.linalg.pinv(J) @ v


class NoNullSpace(MinEnergy):
    """Wrong [ii]: law (6) without its null-space term, that is law [i] on [ii]'s task."""


class HalfGradient(Avoid):
    """Wrong [ii]: grad H_obs with the printed factor 1/2 of eq. (8) (E3)."""

    half = 0.5


class Zero(_Task):
    """Wrong: no command at all."""

    def __call__(self, model, data):
        return np.zeros(model.nv)
