"""Kinetic-energy-minimizing joint velocity command of exercise 1 [i], eq. (2).

    q'_r^[i] = J_M#(q) (p'_d + kp (p_d(t) - p)),    p_d(t) = p(0) + p'_d t,

with J_M# = M^-1 J^T (J M^-1 J^T)^-1 the inertia-weighted pseudoinverse. With kp = 0 it
is the exam's open-loop value J_M# p'_d; kp > 0 closes the task-space loop on the
position of P that MuJoCo reports, so the line is tracked without drift.

The law is a velocity *command*: it returns q'_r (also kept in ``qdot_r``) and leaves
the torques to a low-level loop (sim.actuation). Its per-step values are
plain floats and tuples, so that nothing on the step path goes through numpy for 2- or
3-vectors. ``min_energy_velocity`` is the plain numpy
reference of the same formula, and ``BatchedMinEnergyVelocity`` the law for many
episodes at once (a mujoco.batch.Batch, (nsim, ...) arrays).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from controllers.weighted_pseudoinverse import (
    BatchedWeightedPseudoinverse,
    WeightedPseudoinverse,
    weighted_pseudoinverse,
)

if TYPE_CHECKING:
    from mujoco.batch import Batch


class MinEnergyVelocity:
    """q'_r^[i] of eq. (2) along the line p_d(t) = p(0) + p'_d t.

    A law of the sim.law contract: ``MinEnergyVelocity(model, setup)`` reads
    ``task.pdot_d`` and ``controller.{kp, sigma_min, damping}`` from the scenario's
    setup; a keyword argument overrides the setup's value.

    Args:
        model: the compiled RPR model.
        setup: the scenario's data (sim.law), or None when every keyword is given.
        pdot_d: (2,) desired end-effector velocity p'_d [m/s].
        kp: task-space position gain [1/s]; 0 gives the exam's open-loop command.
        sigma_min: threshold of the damped solve (see WeightedPseudoinverse).
        damping: damping of that solve.
        site: name of the end-effector site P.

    Attributes:
        qdot_r: (3,) tuple, the last command [rad/s, m/s, rad/s].
        qdot_task: (3,) tuple, its task part J_M# v (the command itself for this law).
        error: (2,) tuple, the last task error p_d - p [m].
        pinv: the weighted pseudoinverse at the last state.
    """

    def __init__(self, model: mujoco.MjModel, setup: Mapping[str, Any] | None = None, *,
                 pdot_d: Sequence[float] | None = None, kp: float | None = None,
                 sigma_min: float | None = None, damping: float | None = None,
                 site: str = "ee"):
        cfg = option_source(setup, "controller")
        if pdot_d is None:
            pdot_d = option_source(setup, "task")["pdot_d"]
        kp = cfg.get("kp", 0.0) if kp is None else kp
        sigma_min = cfg.get("sigma_min", 1e-4) if sigma_min is None else sigma_min
        damping = cfg.get("damping", 1e-3) if damping is None else damping
        if len(pdot_d) != 2:
            raise ValueError(f"expected pdot_d of 2 numbers, got {len(pdot_d)}")
        self.pinv = WeightedPseudoinverse(model, site, sigma_min=sigma_min, damping=damping)
        self._update = self.pinv.update  # bound once: the step calls it
        self._rows = self.pinv.rows  # the update's named floats, filled in place
        self.site_id = self.pinv.site_id
        self.pdot_d = (float(pdot_d[0]), float(pdot_d[1]))  # [m/s]
        self.kp = float(kp)  # [1/s]
        self.qdot_r: tuple[float, ...] = (0.0,) * model.nv  # (3,)
        self.qdot_task: tuple[float, ...] = self.qdot_r  # (3,)
        self.error = (0.0, 0.0)  # (2,) [m]
        self.p0 = (0.0, 0.0)  # p(0) [m]
        self.t0 = 0.0  # [s]
        self._ee = np.zeros(3).data  # (3,) data.site_xpos[site] once bound [m]
        self._data: mujoco.MjData | None = None  # the MjData the views belong to

    def bind(self, data: mujoco.MjData) -> None:
        """Bind the views of ``data`` the step reads (done by ``reset``)."""
        self._ee = data.site_xpos[self.site_id].data  # (3,) live, read each step
        self._data = data

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Start the line at the current end-effector position and time."""
        self.bind(data)
        x = self._ee
        self.p0 = (float(x[0]), float(x[1]))
        self.t0 = float(data.time)

    def _task(self, model: mujoco.MjModel, data: mujoco.MjData
              ) -> tuple[float, float, float, float]:
        """The eq. (2) block of laws [i] and [ii]: v = p'_d + kp (p_d(t) - p), and P.

        Updates the pseudoinverse's rows (J, J_M#) at the current state (after
        mj_step1) and sets ``error``.

        Returns:
            The task velocity v (2,) [m/s] and P's x, y [m].
        """
        if data is not self._data:
            self.bind(data)
        self._update(model, data)  # J and J_M# in self._rows (WeightedPseudoinverse)
        t = data.time - self.t0
        px, py, _ = self._ee.tolist()
        (ox, oy), (vx, vy), kp = self.p0, self.pdot_d, self.kp
        e0 = ox + vx * t - px
        e1 = oy + vy * t - py
        self.error = (e0, e1)
        return vx + kp * e0, vy + kp * e1, px, py

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """q'_r^[i] (3,) at the current state (after mj_step1); also kept in ``qdot_r``."""
        v0, v1, _, _ = self._task(model, data)
        r = self._rows
        self.qdot_r = self.qdot_task = q = (r.wx0 * v0 + r.wy0 * v1, r.wx1 * v0 + r.wy1 * v1,
                                            r.wx2 * v0 + r.wy2 * v1)  # J_M# v
        return q


def option_source(setup: Mapping[str, Any] | None, section: str) -> Mapping[str, Any]:
    """Section ``section`` of a law's setup (an empty mapping when absent)."""
    if setup is None:
        return {}
    return setup.get(section) or {}


# No damping by default; sigma_min's default mutated alone is equivalent (no damping to add,
# and the flag is dropped).
def min_energy_velocity(M: np.ndarray, J: np.ndarray, v: np.ndarray, *,
                        sigma_min: float = 0.0,  # pragma: no mutate
                        damping: float = 0.0) -> np.ndarray:
    """Reference eq. (2): J_M# v (n,) for M (n, n), J (m, n), v (m,), in plain numpy."""
    JM, _ = weighted_pseudoinverse(M, J, sigma_min=sigma_min, damping=damping)
    return JM @ np.asarray(v, dtype=float)


class BatchedMinEnergyVelocity:
    """q'_r^[i] of eq. (2) for the nsim episodes of a mujoco.batch.Batch at once.

    Built from one ``MinEnergyVelocity`` per episode (its p'_d, kp, sigma_min, damping),
    it evaluates the same formula as arrays over the episodes, on the batch's fields
    after the velocity stage (BatchedWeightedPseudoinverse); no Python loop over
    episodes. The buffers are component-major, one contiguous (nsim,) row per component
    (``qdot_rT`` is (nv, nsim)), allocated once and written in place; the (nsim, ...)
    attributes are views of them. Both task directions go through one call each.

    Args:
        model: the compiled model (the structure every episode shares).
        batch: the persistent mujoco.batch.Batch.
        laws: one law per episode, in the batch's order.

    Attributes:
        qdot_r: (nsim, nv) the last commands.
        qdot_task: (nsim, nv) their task part J_M# v (the commands themselves here).
        error: (nsim, 2) the last task errors p_d - p [m].
        pinv: the batched weighted pseudoinverse.
    """

    def __init__(self, model: mujoco.MjModel, batch: Batch, laws: Sequence[MinEnergyVelocity]):
        nsim, nv = int(batch.nsim), int(model.nv)
        if len(laws) != nsim:
            raise ValueError(f"expected one law per episode ({nsim}), got {len(laws)}")
        sites = {law.site_id for law in laws}
        if len(sites) != 1:
            raise ValueError(f"expected the same end-effector site in every episode, got {sites}")
        self.site_id = sites.pop()
        self.pinv = BatchedWeightedPseudoinverse(
            model, batch, self.site_id, sigma_min=np.array([law.pinv.sigma_min for law in laws]),
            damping=np.array([law.pinv.damping for law in laws]))
        self.pdot_d = np.array([law.pdot_d for law in laws], dtype=float).T  # (2, nsim) [m/s]
        self.kp = np.array([law.kp for law in laws], dtype=float)  # (nsim,) [1/s]
        self._site = batch.bind("site_xpos")[:, self.site_id, 0:2].T  # (2, nsim) P, live
        self._time = batch.bind("time")
        self.p0 = np.zeros((2, nsim))  # [m]
        self.t0 = np.zeros(nsim)  # [s]
        self._pT = np.zeros((2, nsim))  # P [m]
        self._eT = np.zeros((2, nsim))  # p_d - P [m]
        self.error = self._eT.T
        self._v = np.zeros((2, nsim))  # task velocities [m/s]
        self._y = np.zeros((2, nsim))  # (J M^-1 J^T)^-1 v
        self._t = np.zeros(nsim)
        self._pair = np.zeros((2, nsim))
        self.qdot_rT = np.zeros((nv, nsim))
        self.qdot_r = self.qdot_rT.T
        self._taskT = self.qdot_rT
        self.qdot_task = self._taskT.T
        self._tmp = np.zeros((nv, nsim))

    def reset(self) -> None:
        """Start each line at its episode's end-effector position and time."""
        self.p0[:] = self._site
        self.t0[:] = self._time

    def _task(self) -> None:
        """Task velocities v = p'_d + kp (p_d(t) - p) and y = (J M^-1 J^T)^-1 v."""
        e, v, y, t, pair = self._eT, self._v, self._y, self._t, self._pair
        np.copyto(self._pT, self._site)
        np.subtract(self._time, self.t0, out=t)
        np.multiply(self.pdot_d, t, out=e)
        e += self.p0
        e -= self._pT
        np.multiply(self.kp, e, out=v)
        v += self.pdot_d
        # y_x = i_xx v_x + i_xy v_y, y_y = i_xy v_x + i_yy v_y, both rows at once.
        inv = self.pinv._invT
        np.multiply(inv[0:2], v[0], out=y)
        np.multiply(inv[1:3], v[1], out=pair)  # pragma: no mutate (inv has 3 rows: 1:4 is 1:3)
        y += pair

    def _apply(self, y: np.ndarray, out: np.ndarray) -> None:
        """Write M^-1 J^T y into ``out`` (nv, nsim) for y (2, nsim)."""
        XT = self.pinv._XT  # (2, nv, nsim)
        np.multiply(XT[0], y[0], out=out)
        np.multiply(XT[1], y[1], out=self._tmp)
        out += self._tmp

    def __call__(self) -> np.ndarray:
        """q'_r^[i] (nv, nsim) at the episodes' current states (a buffer, component-major)."""
        self.pinv.update()
        self._task()
        self._apply(self._y, self.qdot_rT)
        return self.qdot_rT
