"""Exercise 2: finite-time state-to-rest control, tau = M(q) u(t) + c(q, qdot) + g(q).

The feedback linearization (10) turns the robot into qddot = u; u(t) is the acceleration
of the cubic state-to-rest plan (13) over T (sim.analytic.stop_to_rest):

    u(t) = (2 qdot0 / T)(t/T - 1) for t in [0, T],  u = 0 for t >= T,        (15, E8)

so the robot reaches q_f = q0 + T qdot0 / 3 at rest at t = T and, from then on,
tau = c + g = g(q) holds it there. qdot0 is the robot's velocity when the law starts
(``reset``). ``formulas="printed"`` uses the printed (15), u = (2 qdot0 / T^2)(t/T - 1).

Three forms of the same law:

- ``StopToRest``: the per-step path of the loop. M u by mujoco.mj_mulM on the inertia
  MuJoCo factorized in mj_step1, c + g = data.qfrc_bias, buffers allocated in reset.
- ``reference_torque``: plain numpy (dense M from mj_fullM), the reference the fast
  path is tested against.
- ``BatchedStopToRest``: many episodes at once, (nsim, nv) arrays, for the sweep.
"""

from __future__ import annotations

from typing import Literal

import mujoco
import numpy as np

Formulas = Literal["corrected", "printed"]


def _slope(qdot0: np.ndarray, T: float | np.ndarray, formulas: Formulas) -> np.ndarray:
    """The factor of (t/T - 1) in u(t): 2 qdot0 / T (corrected) or 2 qdot0 / T^2 (printed)."""
    if formulas == "printed":
        return 2.0 * qdot0 / (T * T)
    return 2.0 * qdot0 / T


def _check_actuation(model: mujoco.MjModel) -> None:
    """One motor of gear 1 per dof, in dof order, so that ctrl = tau."""
    ok = model.nu == model.nv
    if ok:
        for i in range(model.nu):
            dof = int(model.jnt_dofadr[model.actuator_trnid[i, 0]])
            if (dof != i or model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT
                    or model.actuator_gear[i, 0] != 1.0):
                ok = False
                break
    if not ok:
        raise ValueError("stop_to_rest expects one joint motor of gear 1 per dof, in dof order")


class StopToRest:
    """tau = M(q) u(t) + c(q, qdot) + g(q), eq. (10) with u of (15); any n joints.

    Args:
        T: motion time [s] (after any time scaling).
        formulas: "corrected" (errata E8 applied) or "printed" (eq. (15) as printed).
    """

    def __init__(self, T: float, *, formulas: Formulas = "corrected"):
        if not T > 0:
            raise ValueError(f"T must be positive, got {T}")
        self.T = float(T)  # [s]
        self.formulas: Formulas = formulas
        self.qdot0 = np.zeros(0)  # (n,) [rad/s], set by reset
        self.t0 = 0.0  # [s] time at reset
        self._slope = np.zeros(0)  # (n,) [rad/s^2]
        self._u = np.zeros(0)  # (n,) [rad/s^2]
        self._Mu = np.zeros(0)  # (n,) [N m]

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture qdot0 and the start time; allocate the buffers."""
        _check_actuation(model)
        self.qdot0 = data.qvel.copy()
        self.t0 = float(data.time)
        self._slope = _slope(self.qdot0, self.T, self.formulas)
        self._u = np.zeros(model.nv)
        self._Mu = np.zeros(model.nv)

    def acceleration(self, t: float) -> np.ndarray:
        """u(t) [rad/s^2], (n,), at time t [s] since reset (a fresh array)."""
        if t >= self.T:
            return np.zeros_like(self._slope)
        return self._slope * (t / self.T - 1.0)

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write tau into data.ctrl; data is after mj_step1 (M factorized, qfrc_bias)."""
        t = data.time - self.t0
        if t >= self.T:
            # u = 0: tau = c + g, which holds the robot at rest.
            data.ctrl[:] = data.qfrc_bias
            return
        np.multiply(self._slope, t / self.T - 1.0, out=self._u)
        mujoco.mj_mulM(model, data, self._Mu, self._u)
        np.add(self._Mu, data.qfrc_bias, out=data.ctrl)


def reference_torque(
    M: np.ndarray,
    bias: np.ndarray,
    qdot0: np.ndarray,
    T: float,
    t: float,
    *,
    formulas: Formulas = "corrected",
) -> np.ndarray:
    """Plain numpy eq. (10): tau = M u(t) + (c + g), the reference of StopToRest.

    Args:
        M: (n, n) inertia matrix [kg m^2].
        bias: (n,) c(q, qdot) + g(q) [N m].
        qdot0: (n,) velocity at t = 0 [rad/s].
        T: motion time [s].
        t: time since the start [s].
        formulas: "corrected" or "printed".
    """
    qdot0 = np.asarray(qdot0, dtype=float)
    u = np.zeros_like(qdot0) if t >= T else _slope(qdot0, T, formulas) * (t / T - 1.0)
    return np.asarray(M) @ u + np.asarray(bias)


class BatchedStopToRest:
    """The same law for nsim episodes at once, each with its own qdot0 and T.

    It reads MuJoCo's sparse inertia (the ``M`` field of mjData, lower triangle in CSR
    order given by model.M_rowadr / M_colind) and qfrc_bias of every episode, as bound
    by mujoco.batch.Batch after the velocity stage.

    Args:
        model: the compiled model.
        qdot0: (nsim, n) initial velocities [rad/s].
        T: (nsim,) motion times [s].
        formulas: "corrected" or "printed".
    """

    def __init__(self, model: mujoco.MjModel, qdot0: np.ndarray, T: np.ndarray, *,
                 formulas: Formulas = "corrected"):
        _check_actuation(model)
        qdot0 = np.asarray(qdot0, dtype=float)
        T = np.asarray(T, dtype=float)
        nsim, nv = qdot0.shape
        self.T = T  # (nsim,) [s]
        self._inv_T = 1.0 / T  # (nsim,)
        self._slope = _slope(qdot0, T[:, None], formulas)  # (nsim, nv)
        # Sparse lower-triangular entries of M: row, column of each stored value.
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        cols = np.asarray(model.M_colind)
        self._entries = [(k, int(r), int(c)) for k, (r, c) in enumerate(zip(rows, cols,
                                                                           strict=True))]
        self._u = np.zeros((nsim, nv))
        self._s = np.zeros(nsim)
        self._tmp = np.zeros(nsim)

    def __call__(self, t: float, M: np.ndarray, bias: np.ndarray, out: np.ndarray) -> None:
        """Write tau (nsim, nv) into ``out`` from sparse M (nsim, nM), bias (nsim, nv)."""
        s, u, tmp = self._s, self._u, self._tmp
        # s = min(t/T - 1, 0): u = slope * s vanishes from t = T on.
        np.multiply(self._inv_T, t, out=s)
        s -= 1.0
        np.minimum(s, 0.0, out=s)
        np.multiply(self._slope, s[:, None], out=u)
        out[...] = bias
        for k, r, c in self._entries:
            np.multiply(M[:, k], u[:, c], out=tmp)
            out[:, r] += tmp
            if r != c:
                np.multiply(M[:, k], u[:, r], out=tmp)
                out[:, c] += tmp
