"""Exercise 2: finite-time state-to-rest control, tau = M(q) u(t) + c(q, qdot) + g(q).

The feedback linearization (10) turns the robot into qddot = u; u(t) is the acceleration
of the cubic state-to-rest plan (13) over T (sim.analytic.cubic_rest_plan):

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

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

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


def scaled_time(qdot0: Sequence[float], A_max: Sequence[float], *,
                formulas: Formulas = "corrected") -> float:
    """T' = k T, the minimum uniform time scaling of (16) that keeps |qddot_i| <= A_max,i.

    The cubic's largest acceleration is at t = 0, 2 |qdot0_i| / T' (E7), so the worst
    joint i* = argmax |qdot0_i| / A_max,i sets T' = 2 |qdot0_i*| / A_max,i* (E9);
    "printed" uses the printed k = (1/T) sqrt(2 |qdot0_i*| / A_max,i*), so that
    T' = k T = sqrt(2 |qdot0_i*| / A_max,i*). Either way T' does not depend on T.
    """
    ratios = [abs(v) / a for v, a in zip(qdot0, A_max, strict=True)]
    i = max(range(len(ratios)), key=ratios.__getitem__)
    if formulas == "printed":
        return math.sqrt(2.0 * abs(qdot0[i]) / A_max[i])
    return 2.0 * abs(qdot0[i]) / A_max[i]


class StopToRest:
    """tau = M(q) u(t) + c(q, qdot) + g(q), eq. (10) with u of (15); any n joints.

    A law of the sim.law contract: ``StopToRest(model, setup)`` reads ``controller.{T,
    formulas, A_max, scale_time, time_scaling}``; with ``scale_time`` the motion time is
    T' = k T of (16), from the qdot0 found at reset. The command is tau, one value per
    motor (motor i drives dof i with gear 1).

    Args:
        model: the compiled model (its motors are checked at reset).
        setup: the scenario's data (sim.law), or None when T is given.
        T: motion time [s], overriding the setup's (then no time scaling).
        formulas: "corrected" (errata E8 applied) or "printed" (eq. (15) as printed).
    """

    def __init__(self, model: mujoco.MjModel | None = None,
                 setup: Mapping[str, Any] | None = None, *, T: float | None = None,
                 formulas: Formulas | None = None):
        cfg: Mapping[str, Any] = (setup or {}).get("controller") or {}
        self.scale_time = T is None and bool(cfg.get("scale_time", False))
        self.A_max = cfg.get("A_max")
        if T is None:
            T = cfg.get("T")
        if T is None or not T > 0:
            raise ValueError(f"T must be positive, got {T}")
        if formulas is None:
            formulas = cfg.get("formulas", "corrected")
        self.time_scaling: Formulas = cfg.get("time_scaling") or formulas
        self.T_plan = float(T)  # [s] before any scaling
        self.T = float(T)  # [s] the motion time run
        self.formulas: Formulas = formulas
        self.qdot0 = np.zeros(0)  # (n,) [rad/s], set by reset
        self.t0 = 0.0  # [s] time at reset
        self._slope = np.zeros(0)  # (n,) [rad/s^2]
        self._u = np.zeros(0)  # (n,) [rad/s^2]
        self._Mu = np.zeros(0)  # (n,) [N m]

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture qdot0 and the start time (and T' of (16)); allocate the buffers."""
        _check_actuation(model)
        self.qdot0 = data.qvel.copy()
        self.t0 = float(data.time)
        if self.scale_time:
            if self.A_max is None:
                raise ValueError("scale_time needs controller.A_max")
            self.T = scaled_time(self.qdot0.tolist(), self.A_max, formulas=self.time_scaling)
        self._slope = _slope(self.qdot0, self.T, self.formulas)
        self._u = np.zeros(model.nv)
        self._Mu = np.zeros(model.nv)

    def acceleration(self, t: float) -> np.ndarray:
        """u(t) [rad/s^2], (n,), at time t [s] since reset (a fresh array)."""
        if t >= self.T:  # pragma: no mutate (t > T is equivalent: u(T) = slope (T/T - 1) = 0)
            return np.zeros_like(self._slope)
        return self._slope * (t / self.T - 1.0)

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Tau (nv,) of the state after mj_step1 (M factorized, qfrc_bias), a buffer."""
        t = data.time - self.t0
        if t >= self.T:
            # u = 0: tau = c + g, which holds the robot at rest.
            self._Mu[:] = data.qfrc_bias
            return self._Mu
        np.multiply(self._slope, t / self.T - 1.0, out=self._u)
        mujoco.mj_mulM(model, data, self._Mu, self._u)
        self._Mu += data.qfrc_bias
        return self._Mu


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
    if t >= T:  # pragma: no mutate (t > T is equivalent: u(T) = slope (T/T - 1) = 0)
        u = np.zeros_like(qdot0)
    else:
        u = _slope(qdot0, T, formulas) * (t / T - 1.0)
    return np.asarray(M) @ u + np.asarray(bias)


class BatchedStopToRest:
    """The same law for nsim episodes at once, each with its own qdot0 and T.

    It reads MuJoCo's sparse inertia (the ``M`` field of mjData, lower triangle in CSR
    order given by model.M_rowadr / M_colind) and qfrc_bias of every episode, as bound
    by mujoco.batch.Batch after the velocity stage.

    Fast path: with ``compiled`` (the default) a call is one numba kernel
    (controllers.kernels.stop_to_rest, the same operations in the same order, episode
    by episode; this module itself needs numpy and MuJoCo only, as a student's file);
    ``numpy_tau`` is the numpy form, its reference (tests: the two agree to 1e-12).

    Args:
        model: the compiled model.
        qdot0: (nsim, n) initial velocities [rad/s].
        T: (nsim,) motion times [s].
        formulas: "corrected" or "printed".
        compiled: run the kernel (False: the numpy form).
    """

    def __init__(self, model: mujoco.MjModel, qdot0: np.ndarray, T: np.ndarray, *,
                 formulas: Formulas = "corrected", compiled: bool = True):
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
        self.compiled = bool(compiled)
        # The kernel's sparse pattern: row and column of each stored entry of M.
        self._rows = rows.astype(np.int64)
        self._cols = cols.astype(np.int64)
        self._t = np.zeros(nsim)  # a time given as one float, for every episode
        if self.compiled:
            from controllers.kernels.stop_to_rest import tau  # numba, compiled on first use

            self._kernel = tau

    def __call__(self, t: float | np.ndarray, M: np.ndarray, bias: np.ndarray,
                 out: np.ndarray) -> None:
        """Write tau (nsim, nv) into ``out`` from sparse M (nsim, nM), bias (nsim, nv).

        ``t`` [s] is the time since the start, one for all or (nsim,) per episode.
        """
        if not self.compiled:
            self.numpy_tau(t, M, bias, out)
            return
        times = t if isinstance(t, np.ndarray) and t.ndim == 1 else self._t
        if times is self._t:
            self._t[:] = t
        self._kernel(self._inv_T, self._slope, times, M, bias, self._rows, self._cols, out)

    def numpy_tau(self, t: float | np.ndarray, M: np.ndarray, bias: np.ndarray,
                  out: np.ndarray) -> None:
        """The call's numpy form, the kernel's reference: tau (nsim, nv) into ``out``."""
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
