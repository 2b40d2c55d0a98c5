"""Kinetic-energy-minimizing command with null-space obstacle avoidance, exercise 1 [ii].

Eq. (6)::

    q'_r^[ii] = J_M# v + alpha (I - J_M# J) grad H_obs
              = alpha grad H_obs + J_M# (v - alpha J grad H_obs),

with v = p'_d + kp (p_d - p) as in eq. (2) and H_obs the clearance of eq. (7). The
null-space term moves the body away from the obstacle without changing J q'_r = v.

The clearance is measured on MuJoCo's own geometry: the link geoms are capsules
(thin rods) whose axis segments the law reads from ``geom_xpos``/``geom_xmat``; the
gradient is eq. (8) with erratum E3 (no 1/2), (da/dq)^T (a - P_obs)/||a - P_obs||, with
da/dq from ``mj_jac`` at the closest point a on its body. Where the closest link
switches (footnote 2) it is central differences of H_obs instead, evaluated with
mj_kinematics on a scratch MjData and counted. ``obstacle_avoidance`` is the plain
numpy reference of eq. (6).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from controllers.min_energy_velocity import MinEnergyVelocity
from controllers.weighted_pseudoinverse import weighted_pseudoinverse

LINK_GEOMS = ("link1_geom", "link2_geom", "link3_geom")


class ObstacleAvoidance(MinEnergyVelocity):
    """q'_r^[ii] of eq. (6) along the line p_d(t) = p(0) + p'_d t.

    Args:
        model: the compiled RPR model.
        pdot_d: (2,) desired end-effector velocity [m/s].
        center: (2,) obstacle centre P_obs [m].
        radius: obstacle radius r [m].
        alpha: step size of the null-space gradient term [rad^2/(m s) ...] (>= 0).
        kp: task-space position gain [1/s].
        sigma_min: threshold of the damped solve (see WeightedPseudoinverse).
        damping: damping of that solve.
        switch_tol: a jump of the closest point, or a tie between two links at points
            farther apart, larger than this counts as a switch [m].
        fd_step: step of the central differences at a switch [rad | m].
        link_geoms: names of the capsule geoms that make up the body, in link order.
        site: name of the end-effector site P.

    Attributes:
        qdot_r: (3,) tuple, the last command q'_r^[ii].
        qdot_task: (3,) tuple, its task part J_M# v (= q'_r^[i] at the same state).
        H: clearance H_obs at the last state [m] (signed).
        grad: (3,) tuple, grad H_obs at the last state.
        closest: (2,) tuple, closest point a of the body [m].
        link: index of the closest link.
        used_fd: whether the last gradient came from finite differences.
        n_fd: number of finite-difference gradients since construction.
    """

    def __init__(self, model: mujoco.MjModel, *, pdot_d: Sequence[float],
                 center: Sequence[float], radius: float, alpha: float, kp: float = 0.0,
                 sigma_min: float = 1e-4, damping: float = 1e-3, switch_tol: float = 1e-3,
                 fd_step: float = 1e-3, link_geoms: Sequence[str] = LINK_GEOMS,
                 site: str = "ee"):
        super().__init__(model, pdot_d=pdot_d, kp=kp, sigma_min=sigma_min, damping=damping,
                         site=site)
        self.center = (float(center[0]), float(center[1]))  # [m]
        self.radius = float(radius)  # [m]
        self.alpha = float(alpha)
        self.switch_tol = float(switch_tol)  # [m]
        self.fd_step = float(fd_step)  # [rad | m]
        self.geom_ids = [model.geom(g).id for g in link_geoms]
        for name, g in zip(link_geoms, self.geom_ids, strict=True):
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
                raise ValueError(f"expected geom {name!r} to be a capsule (a rod)")
        self.body_ids = [int(model.geom_bodyid[g]) for g in self.geom_ids]
        self.half = [float(model.geom_size[g, 1]) for g in self.geom_ids]  # [m] half-lengths
        self.H = math.inf  # [m]
        self.grad: tuple[float, ...] = (0.0,) * model.nv  # (3,)
        self.closest = (0.0, 0.0)  # (2,) [m]
        self.used_fd = False
        self.link = -1
        self.n_fd = 0
        self._has_prev = False  # whether ``closest`` holds the previous step's point
        self._point = np.zeros(3)  # (3,) closest point for mj_jac [m]
        self._jacp = np.zeros((3, model.nv))  # (3, nv)
        self._fd_data = mujoco.MjData(model)
        self._fd_grad = np.zeros(model.nv)  # (3,)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Start the line here; forget the previous closest point."""
        super().reset(model, data)
        self._has_prev = False
        self._fd_data = mujoco.MjData(model)

    def clearance_of(
        self, data: mujoco.MjData
    ) -> tuple[float, int, float, float, float, float, float]:
        """Signed H_obs of the body in ``data`` (kinematics computed), eq. (7).

        Returns:
            (H [m], closest link, a_x, a_y [m], z of a [m], gap to the next link [m],
            distance between a and that link's closest point [m]).
        """
        xpos, xmat = data.geom_xpos.tolist(), data.geom_xmat.tolist()
        cx, cy = self.center
        best = second = math.inf
        link = -1
        ax = ay = az = bx = by = 0.0
        for k, g in enumerate(self.geom_ids):
            h = self.half[k]
            # Capsule axis (its local z), from the "from" end to the "to" end.
            x, r = xpos[g], xmat[g]
            dx, dy = 2.0 * h * r[2], 2.0 * h * r[5]
            sx, sy = x[0] - 0.5 * dx, x[1] - 0.5 * dy
            dd = dx * dx + dy * dy
            u = ((cx - sx) * dx + (cy - sy) * dy) / dd if dd > 0.0 else 0.0
            u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
            px, py = sx + u * dx, sy + u * dy
            dist = math.hypot(px - cx, py - cy)
            if dist < best:
                second, bx, by = best, ax, ay
                best, link, ax, ay, az = dist, k, px, py, x[2]
            elif dist < second:
                second, bx, by = dist, px, py
        return best - self.radius, link, ax, ay, az, second - best, math.hypot(bx - ax, by - ay)

    def _gradient_fd(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """Central differences of H_obs in q (footnote 2)."""
        fd = self._fd_data
        out = self._fd_grad
        fd.qpos[:] = data.qpos
        step = self.fd_step
        for i in range(model.nv):
            q0 = float(data.qpos[i])
            fd.qpos[i] = q0 + step
            mujoco.mj_kinematics(model, fd)
            hp = self.clearance_of(fd)[0]
            fd.qpos[i] = q0 - step
            mujoco.mj_kinematics(model, fd)
            hm = self.clearance_of(fd)[0]
            fd.qpos[i] = q0
            out[i] = (hp - hm) / (2.0 * step)
        return tuple(out.tolist())

    def gradient(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """H_obs, grad H_obs and the closest point at the current state."""
        h, link, ax, ay, az, gap, separation = self.clearance_of(data)
        prev = self.closest
        self.H = h
        self.closest = (ax, ay)
        self.link = link
        nx, ny = ax - self.center[0], ay - self.center[1]
        norm = math.hypot(nx, ny)
        tol = self.switch_tol
        # Footnote 2: the closest point jumped, or two links tie at distinct points.
        if self._has_prev and math.hypot(ax - prev[0], ay - prev[1]) > tol \
                or gap < tol and separation > tol or norm <= 1e-12:
            self.grad = self._gradient_fd(model, data)
            self.used_fd = True
            self.n_fd += 1
        else:
            # Eq. (8), erratum E3: (da/dq)^T (a - P_obs) / ||a - P_obs||.
            pt = self._point
            pt[:] = (ax, ay, az)
            jac = self._jacp
            mujoco.mj_jac(model, data, jac, None, pt, self.body_ids[link])
            nx /= norm
            ny /= norm
            j0, j1, _ = jac.tolist()
            self.grad = (j0[0] * nx + j1[0] * ny, j0[1] * nx + j1[1] * ny,
                         j0[2] * nx + j1[2] * ny)
            self.used_fd = False
        self._has_prev = True

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """q'_r^[ii] (3,) at the current state (after mj_step1); also kept in ``qdot_r``."""
        pinv = self.pinv
        pinv.update(model, data)
        v0, v1 = self.task_velocity(data)
        self.qdot_task = pinv.apply(v0, v1)
        self.gradient(model, data)
        a = self.alpha
        g0, g1, g2 = self.grad
        w0, w1 = pinv.task_of(g0, g1, g2)
        r0, r1, r2 = pinv.apply(v0 - a * w0, v1 - a * w1)
        self.qdot_r = (a * g0 + r0, a * g1 + r1, a * g2 + r2)
        return self.qdot_r


def obstacle_avoidance(M: np.ndarray, J: np.ndarray, v: np.ndarray, grad: np.ndarray, *,
                       alpha: float, sigma_min: float = 0.0, damping: float = 0.0) -> np.ndarray:
    """Reference eq. (6) in plain numpy: J_M# v + alpha (I - J_M# J) grad (n,)."""
    JM, _ = weighted_pseudoinverse(M, J, sigma_min=sigma_min, damping=damping)
    n = len(M)
    return JM @ np.asarray(v, float) + alpha * (np.eye(n) - JM @ J) @ np.asarray(grad, float)
