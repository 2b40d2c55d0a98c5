"""Exercise 3 [ii]: constrained inverse dynamics (25) with zero constraint force.

    tau = M(q) F(q) vdot_d + c(q, qdot) + g(q) - M(q) E Adot(q) qdot        (25)

With lambda_d = 0 the law is the free robot's inverse dynamics of the joint acceleration
that keeps P on the line, ``qddot_d = F(q) vdot_d - E Adot(q) qdot``: it asks the
constraint for no force at all.

Fast path: M(q) is MuJoCo's own inertia, the three robot entries of the sparse
``data.M`` that mj_step1 just built (read at addresses looked up once), and c + g is
``qfrc_bias`` of the same step; F, E, Adot and the 2x2 product are scalar Python math
on q2 and qdot2. Using MuJoCo's M and bias rather than the analytic ones makes the law
the exact inverse dynamics of the simulated plant, whatever detail its MJCF carries
(the tests show the two agree to 1e-9 anyway); reading three entries is cheaper than a
``mj_mulM`` call through the bindings. ``tau_reference`` is the plain numpy form on the
analytic model; the tests hold the two to 1e-9. ``BatchedConstrainedInverseDynamics``
is the same law for many episodes at once (mujoco.batch, (nsim,) arrays).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, Literal

import mujoco
import numpy as np

from sim.analytic.pr_segment import TIMING_LAWS, PathCubic, PRSegment, Q2Cubic
from sim.kernels import jit

if TYPE_CHECKING:
    from mujoco.batch import Batch

Formulas = Literal["corrected", "printed"]


class ConstrainedInverseDynamics:
    """Law (25) with lambda_d = 0 along a timing law on the segment AB.

    A law of the sim.law contract: ``ConstrainedInverseDynamics(model, setup)`` builds
    the analytic robot from ``params`` and the timing law from ``controller.{T, timing,
    formulas}``; a keyword argument overrides the setup.

    Args:
        model: the compiled model (unused until reset: names are looked up there).
        setup: the scenario's data (sim.law), or None when robot and plan are given.
        robot: the analytic model (geometry of the line, for F, E, Adot).
        plan: a timing law of sim.analytic.pr_segment (``vdot_d(t)``; ``sddot(t)`` for
            the printed law).
        formulas: "corrected" (errata E11-E13 applied) or "printed": F with the sign of
            the printed F(q0) = (4.27, 1) and vdot_d = sddot_d, as the solution prints.
        joints: names of the prismatic and revolute joints (q1, q2).
        actuators: names of their motors (gear 1).
    """

    def __init__(
        self,
        model: mujoco.MjModel | None = None,
        setup: Mapping[str, Any] | None = None,
        *,
        robot: PRSegment | None = None,
        plan: Any = None,
        formulas: Formulas | None = None,
        joints: tuple[str, str] = ("q1", "q2"),
        actuators: tuple[str, str] = ("f1", "tau2"),
    ):
        cfg: Mapping[str, Any] = (setup or {}).get("controller") or {}
        if robot is None:
            if setup is None:
                raise ValueError("expected a setup or an analytic robot")
            robot = PRSegment.from_params(SimpleNamespace(**setup["params"]))
        if plan is None:
            plan = TIMING_LAWS[cfg.get("timing", "path_cubic")](robot, float(cfg.get("T", 2.0)))
        if formulas is None:
            formulas = cfg.get("formulas", "corrected")
        if formulas not in ("corrected", "printed"):
            raise ValueError(f"expected formulas 'corrected' or 'printed', got {formulas!r}")
        self.robot = robot
        self.plan = plan
        self.formulas = formulas
        self.joints = joints
        self.actuators = actuators
        self._printed = formulas == "printed"
        self._vdot_d = plan.sddot if self._printed else plan.vdot_d
        self._L = robot.L  # [m]
        self._dx = robot.dx  # x_A - x_B [m]
        self._dy = robot.dy  # y_A - y_B [m]
        self._ready = False

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Look names up and allocate the buffers (once per run)."""
        j1, j2 = (model.joint(n) for n in self.joints)
        self._iq2 = int(j2.qposadr[0])
        self._d1, self._d2 = int(j1.dofadr[0]), int(j2.dofadr[0])
        a1, a2 = (model.actuator(n) for n in self.actuators)
        for a, j in ((a1, j1), (a2, j2)):
            if int(a.trnid[0]) != j.id or float(a.gear[0]) != 1.0:
                raise ValueError(f"actuator {a.name} must drive joint {j.name} with gear 1")
        self._u1, self._u2 = a1.id, a2.id
        if {self._u1, self._u2} != {0, 1} or model.nu != 2:
            raise ValueError("expected the two motors to be the model's only actuators")
        # Addresses of M11, M21, M22 in the sparse lower triangle data.M (None: zero).
        self._m11 = _sparse_address(model, self._d1, self._d1)
        self._m21 = _sparse_address(model, self._d2, self._d1)
        self._m22 = _sparse_address(model, self._d2, self._d2)
        if self._m11 is None or self._m22 is None:
            raise ValueError("expected the robot's diagonal inertia in data.M")
        # Views into MjData (valid for its lifetime), so the step reads no attribute twice.
        self._qpos, self._qvel = data.qpos, data.qvel
        self._bias, self._ctrl, self._M = data.qfrc_bias, data.ctrl, data.M
        self._data = data
        self._ready = True

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float]:
        """Tau of (25) (f1, tau2) for the state after mj_step1, in actuator order."""
        if not self._ready or data is not self._data:
            self.reset(model, data)
        L, dx, dy = self._L, self._dx, self._dy
        q2 = self._qpos[self._iq2]
        w2 = self._qvel[self._d2]
        s2, c2 = math.sin(q2), math.cos(q2)
        vdot = self._vdot_d(data.time)
        a2 = L * c2 / dy + L * s2 / dx  # A(q) = (1/dy, a2), eq. (20)
        f1 = a2 if self._printed else -a2  # F(q) = (-a2, 1/dy) (E11)
        adot_qdot = (L * c2 / dx - L * s2 / dy) * w2 * w2  # Adot(q) qdot
        qdd1 = f1 * vdot - dy * adot_qdot  # qddot_d = F vdot - E Adot qdot, E = (dy, 0)
        qdd2 = vdot / dy
        Mv = self._M
        m11, m22 = Mv[self._m11], Mv[self._m22]
        m21 = Mv[self._m21] if self._m21 is not None else 0.0
        bias = self._bias
        tau1 = m11 * qdd1 + m21 * qdd2 + bias[self._d1]  # M qddot_d + c + g
        tau2 = m21 * qdd1 + m22 * qdd2 + bias[self._d2]
        return (tau1, tau2) if self._u1 == 0 else (tau2, tau1)


class BatchedConstrainedInverseDynamics:
    """Law (25) with lambda_d = 0 for the nsim episodes of a mujoco.batch.Batch at once.

    Built from one ``ConstrainedInverseDynamics`` per episode (its robot, timing law and
    formulas; the timing law and the formulas the same in every episode), it evaluates
    the same formula as (nsim,) arrays on the batch's ``qpos``, ``qvel``, sparse ``M``
    and ``qfrc_bias`` after the velocity stage. vdot_d(t) of each episode's timing law
    is evaluated as arrays too (``vdot_d``), from the constants the one-episode plan
    is built with (the tests hold the two forms to rounding).

    Fast path: with ``compiled`` (the default) the law is one call of a numba kernel
    (``_tau_kernel``, the same formulas episode by episode); ``numpy_tau`` is the numpy
    form, its reference (tests: the two agree to 1e-12).

    Args:
        model: the compiled model (the structure every episode shares).
        batch: the persistent mujoco.batch.Batch.
        laws: one law per episode, in the batch's order.
        compiled: run the kernel (False: the numpy form).
    """

    def __init__(self, model: mujoco.MjModel, batch: Batch,
                 laws: Sequence[ConstrainedInverseDynamics], *, compiled: bool = True):
        nsim = int(batch.nsim)
        if len(laws) != nsim:
            raise ValueError(f"expected one law per episode ({nsim}), got {len(laws)}")
        first = laws[0]
        kinds = {(type(law.plan), law.formulas, law.joints, law.actuators) for law in laws}
        if len(kinds) != 1 or type(first.plan) not in (PathCubic, Q2Cubic):
            raise ValueError("expected the same timing law (path_cubic or q2_cubic), formulas, "
                             f"joints and actuators in every episode, got {sorted(map(str, kinds))}")
        first.reset(model, mujoco.MjData(model))  # its name look-ups and actuator checks
        self._iq2, self._d1, self._d2 = first._iq2, first._d1, first._d2
        self._u1, self._u2 = first._u1, first._u2
        self._m11, self._m21, self._m22 = first._m11, first._m21, first._m22
        self.printed = first.formulas == "printed"
        self.timing = "path_cubic" if isinstance(first.plan, PathCubic) else "q2_cubic"
        robots = [law.robot for law in laws]
        self.L = np.array([r.L for r in robots])  # (nsim,) [m]
        self.dx = np.array([r.dx for r in robots])  # x_A - x_B [m]
        self.dy = np.array([r.dy for r in robots])  # y_A - y_B [m]
        self.T = np.array([law.plan.T for law in laws])  # (nsim,) [s]
        self.delta = np.array([r.delta for r in robots])  # |AB| [m]
        # PathCubic's constants: d(x/L)/ds and x_A / L.
        self._up = np.array([-r.dx / (r.delta * r.L) for r in robots])
        self._u0 = np.array([r.A[0] / r.L for r in robots])
        if self.timing == "q2_cubic":
            q2a = np.array([r.ik(np.asarray(r.A))[1] for r in robots])
            self._dq2 = np.array([r.ik(np.asarray(r.B))[1] for r in robots]) - q2a
        self._qpos, self._qvel = batch.bind("qpos"), batch.bind("qvel")
        self._M, self._bias = batch.bind("M"), batch.bind("qfrc_bias")
        self._time = batch.bind("time")
        self.tau = np.zeros((nsim, 2))
        self.compiled = bool(compiled)
        # The kernel's constants: (8, nsim) per episode, and the addresses (-1: M21 is 0).
        dq2 = self._dq2 if self.timing == "q2_cubic" else np.zeros(nsim)
        self._consts = np.array([self.L, self.dx, self.dy, self.T, self.delta, self._up,
                                 self._u0, dq2])
        self._idx = np.array([self._iq2, self._d1, self._d2, self._u1, self._u2, self._m11,
                              -1 if self._m21 is None else self._m21, self._m22], dtype=np.int64)

    def vdot_d(self, t: np.ndarray) -> np.ndarray:
        """(nsim,) the pseudo-acceleration each episode's law follows at times t (nsim,).

        vdot_d of the timing law (E13), or with ``formulas: printed`` the path
        acceleration sddot_d; 0 outside [0, T].
        """
        T = self.T
        inside = (t >= 0.0) & (t <= T)
        r = np.clip(t / T, 0.0, 1.0)
        if self.printed:
            out = self.delta * (6.0 * (1.0 - 2.0 * r) / (T * T))
        elif self.timing == "q2_cubic":
            out = self.dy * self._dq2 * 6.0 * (1.0 - 2.0 * r) / (T * T)
        else:
            k = 6.0 * self.delta / T
            sd = k * r * (1.0 - r)
            sdd = k * (1.0 - 2.0 * r) / T
            up = self._up
            u = self._u0 + up * self.delta * r * r * (3.0 - 2.0 * r)
            w2 = 1.0 - u * u
            w = np.sqrt(w2)
            out = self.dy * (-up * up * u / (w2 * w) * sd * sd - up / w * sdd)
        return np.where(inside, out, 0.0)

    def __call__(self) -> np.ndarray:
        """Tau of (25) (nsim, 2) in actuator order for the current states (a buffer)."""
        if not self.compiled:
            return self.numpy_tau()
        # 0: printed (vdot_d = sddot_d), 1: q2_cubic, 2: path_cubic (read at each call).
        mode = 0 if self.printed else 1 if self.timing == "q2_cubic" else 2
        _tau_kernel(self._qpos, self._qvel, self._M, self._bias, self._time, self._consts,
                    self._idx, mode, self.tau)
        return self.tau

    def numpy_tau(self) -> np.ndarray:
        """Tau of (25) (nsim, 2) as numpy arrays over the episodes: the kernel's reference."""
        L, dx, dy = self.L, self.dx, self.dy
        q2 = self._qpos[:, self._iq2]
        w2 = self._qvel[:, self._d2]
        s2, c2 = np.sin(q2), np.cos(q2)
        vdot = self.vdot_d(self._time)
        a2 = L * c2 / dy + L * s2 / dx  # A(q) = (1/dy, a2), eq. (20)
        f1 = a2 if self.printed else -a2  # F(q) = (-a2, 1/dy) (E11)
        adot_qdot = (L * c2 / dx - L * s2 / dy) * w2 * w2  # Adot(q) qdot
        qdd1 = f1 * vdot - dy * adot_qdot  # qddot_d = F vdot - E Adot qdot, E = (dy, 0)
        qdd2 = vdot / dy
        M = self._M
        m11, m22 = M[:, self._m11], M[:, self._m22]
        m21 = M[:, self._m21] if self._m21 is not None else 0.0
        bias = self._bias
        tau = self.tau
        tau[:, self._u1] = m11 * qdd1 + m21 * qdd2 + bias[:, self._d1]  # M qddot_d + c + g
        tau[:, self._u2] = m21 * qdd1 + m22 * qdd2 + bias[:, self._d2]
        return tau


@jit
def _tau_kernel(qpos: np.ndarray, qvel: np.ndarray, M: np.ndarray, bias: np.ndarray,
                time: np.ndarray, consts: np.ndarray, idx: np.ndarray, mode: int,
                tau: np.ndarray) -> None:
    """Law (25) episode by episode into tau (nsim, 2), the batched law's numpy form on floats.

    The expressions of BatchedConstrainedInverseDynamics.vdot_d and numpy_tau, in their
    order. consts (8, nsim): L, dx, dy, T, |AB|, d(x/L)/ds, x_A / L, q2(B) - q2(A). idx: the
    addresses of q2 in qpos, of dofs q1 and q2, of the two motors, of M11, M21 (-1: zero)
    and M22 in data.M. mode: 0 printed, 1 q2_cubic, 2 path_cubic.
    """
    iq2, d1, d2, u1, u2, m11a, m21a, m22a = (idx[0], idx[1], idx[2], idx[3], idx[4],
                                             idx[5], idx[6], idx[7])
    for e in range(tau.shape[0]):
        L, dx, dy, T = consts[0, e], consts[1, e], consts[2, e], consts[3, e]
        delta = consts[4, e]
        t = time[e]
        vdot = 0.0  # outside [0, T]
        if t >= 0.0 and t <= T:
            r = min(max(t / T, 0.0), 1.0)
            if mode == 0:
                vdot = delta * (6.0 * (1.0 - 2.0 * r) / (T * T))
            elif mode == 1:
                vdot = dy * consts[7, e] * 6.0 * (1.0 - 2.0 * r) / (T * T)
            else:
                up = consts[5, e]
                k = 6.0 * delta / T
                sd = k * r * (1.0 - r)
                sdd = k * (1.0 - 2.0 * r) / T
                u = consts[6, e] + up * delta * r * r * (3.0 - 2.0 * r)
                w2 = 1.0 - u * u
                w = math.sqrt(w2)
                vdot = dy * (-up * up * u / (w2 * w) * sd * sd - up / w * sdd)
        q2 = qpos[e, iq2]
        v2 = qvel[e, d2]
        s2, c2 = math.sin(q2), math.cos(q2)
        a2 = L * c2 / dy + L * s2 / dx  # A(q) = (1/dy, a2), eq. (20)
        f1 = a2 if mode == 0 else -a2  # F(q) = (-a2, 1/dy) (E11)
        adot_qdot = (L * c2 / dx - L * s2 / dy) * v2 * v2  # Adot(q) qdot
        qdd1 = f1 * vdot - dy * adot_qdot  # qddot_d = F vdot - E Adot qdot, E = (dy, 0)
        qdd2 = vdot / dy
        m11, m22 = M[e, m11a], M[e, m22a]
        m21 = M[e, m21a] if m21a >= 0 else 0.0
        tau[e, u1] = m11 * qdd1 + m21 * qdd2 + bias[e, d1]  # M qddot_d + c + g
        tau[e, u2] = m21 * qdd1 + m22 * qdd2 + bias[e, d2]


def _sparse_address(model: mujoco.MjModel, i: int, j: int) -> int | None:
    """Index of M[i, j] (i >= j) in MuJoCo's sparse data.M, or None if it is zero."""
    start, count = int(model.M_rowadr[i]), int(model.M_rownnz[i])
    hits = np.flatnonzero(model.M_colind[start:start + count] == j)
    return start + int(hits[0]) if hits.size else None


def tau_reference(
    robot: PRSegment,
    plan: Any,
    q: np.ndarray,
    qdot: np.ndarray,
    t: float,
    *,
    formulas: Formulas = "corrected",
) -> np.ndarray:
    """Law (25) in plain numpy on the analytic model: the reference of the fast path.

    Args:
        robot: the analytic model.
        plan: the timing law.
        q: joint positions (2,) [m, rad].
        qdot: joint velocities (2,) [m/s, rad/s].
        t: time [s].
        formulas: "corrected" or "printed" (as in ConstrainedInverseDynamics).

    Returns:
        tau (2,) [N, N m].
    """
    q = np.asarray(q, float)
    qdot = np.asarray(qdot, float)
    if formulas == "printed":
        F = robot.F_as_printed(q)
        vdot = plan.sddot(t)
    else:
        F = robot.F(q)
        vdot = plan.vdot_d(t)
    M = robot.inertia(q)
    Adot = robot.A_dot(q, qdot)
    return (M @ F * vdot + robot.coriolis(q, qdot) + robot.gravity(q)
            - M @ np.outer(robot.E, Adot) @ qdot)
