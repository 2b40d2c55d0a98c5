"""The judge's actuation of a law's command: torques as they are, or a velocity loop.

``Torque`` is the stepping loop's controller for a law that returns one torque or force
per actuator (exercises 2 and 3): its command is ``data.ctrl``. ``VelocityLoop`` is the
one for a law that returns a joint velocity command q'_r (exercise 1): the testbed's
low-level joint velocity loop realizes it on the simulated robot with computed torque
on the velocity error::

    tau = M(q) kv (q'_r - q') + c(q, q') + g(q),

so that, with the model exact and no limit active, M q'' + c + g = tau gives
q'' = kv (q'_r - q'): every joint follows its command as a first-order system of
bandwidth kv [rad/s] (time constant 1/kv), decoupled. With the explicit Euler step h of
MuJoCo the discrete response is q'_{k+1} = q'_k + h kv (q'_r - q'_k), stable for
h kv < 2 and without overshoot for h kv <= 1.

c + g is MuJoCo's qfrc_bias and M is MuJoCo's own inertia, both of the state mj_step1
computed. For 3 dofs of a serial chain the product M kv (q'_r - q') is done in plain
floats on the six entries of the sparse lower triangle ``data.M`` (addresses looked up
once) and written through memoryviews of the MjData arrays; otherwise through mj_mulM.
A command of three Python floats (the exam's laws) takes the compiled form of those
plain floats (sim.kernels.velocity_loop.velocity_loop_one), which a test holds to them.

The actuator limits (params.tau_max) are the motors' ctrlrange: MuJoCo clamps the
torque there, and the response is then slower than first order.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from sim.buffers import main_buffer_view
from sim.law import LawError
from sim.law_failures import check_command, describe, law_raised, source_of

if TYPE_CHECKING:
    from mujoco.batch import Batch


class Torque:
    """The stepping loop's controller for a torque law: its command is ``data.ctrl``.

    One value per actuator, in actuator order (exercises 2 and 3).

    Args:
        model: the compiled model.
        law: the law under test (the sim.law contract).
    """

    def __init__(self, model: mujoco.MjModel, law: Any):
        self.law = law
        self.command_size = int(model.nu)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Reset the law (t = 0, after mj_forward)."""
        try:
            self.law.reset(model, data)
        except Exception as exc:
            raise law_raised(exc, self.law) from exc

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """Write the law's command into ``data.ctrl``; return it."""
        try:
            command = self.law(model, data)
        except Exception as exc:
            raise law_raised(exc, self.law) from exc
        try:
            sized = len(command) == self.command_size
        except TypeError:
            sized = False
        if not sized:
            check_command(self.law, command, self.command_size)
        try:
            data.ctrl[:] = command
        except (TypeError, ValueError):
            raise LawError(f"expected {self.command_size} numbers",
                           where=source_of(self.law), returned=describe(command)) from None
        return command


class VelocityCommand(Protocol):
    """A high-level law returning a joint velocity command q'_r (nv floats)."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture what the law needs at t = 0."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """The command q'_r of the current state."""


class VelocityLoop:
    """The sim.loop.Controller: a velocity command plus the computed-torque loop.

    The loop is the testbed's, not the law's: it realizes whatever q'_r the law returns,
    after checking that it is nv numbers (sim.law_failures.check_command).

    Args:
        model: the compiled model; motor i must drive dof i with gear 1.
        command: the high-level law (e.g. MinEnergyVelocity, or a user's law).
        kv: bandwidth of each joint's velocity response [rad/s].
        kernel: for 3 dofs and a command of three Python floats (the exam's laws), write
            the torque with the compiled form of the scalar step
            (sim.kernels.velocity_loop.velocity_loop_one, on one view of the MjData's
            main buffer) rather than in Python floats, which a test holds it to (1e-12).

    Attributes:
        law: the high-level law (``command``).
        command_size: nv, the length of q'_r.
    """

    def __init__(self, model: mujoco.MjModel, command: VelocityCommand, *, kv: float,
                 kernel: bool = True):
        if kv <= 0:
            raise ValueError(f"expected kv > 0, got {kv}")
        _check_actuation(model)
        self.command = self.law = command
        self.command_size = int(model.nv)
        self.kv = float(kv)  # [rad/s]
        self._e = np.zeros(model.nv)  # (nv,) kv (q'_r - q') [rad/s^2, m/s^2]
        self._tau = np.zeros(model.nv)  # (nv,) M kv (q'_r - q')
        # M00, M10, M11, M20, M21, M22 out of data.M in one C call (nv = 3 and all six
        # entries in the sparsity of M, as for a serial chain); else None: mj_mulM.
        adr = _dense_addresses(model) if model.nv == 3 else None
        self._madr = operator.itemgetter(*adr) if adr is not None else None
        self._kernel: Any = None
        self._ints = np.zeros(0, dtype=np.int64)
        if adr is not None and kernel:
            from sim.kernels import velocity_loop as k  # numba, compiled on first use

            m00, m10, m11, m20, m21, m22 = adr
            self._kernel = k.velocity_loop_one
            self._ints = np.zeros(k.ONE_FULL + 9, dtype=np.int64)
            self._ints[k.ONE_FULL:] = [m00, m10, m20, m10, m11, m21, m20, m21, m22]
            # Load its machine code here (numba's cache, 0.1-0.3 s), on a scratch MjData:
            # a grade's judges are forked once the scenario is prepared, and each would
            # load it again at its first step.
            scratch = mujoco.MjData(model)
            buf, offsets = main_buffer_view(
                scratch, (scratch.qvel, scratch.M, scratch.qfrc_bias, scratch.ctrl),
                writeable=True)
            ints = self._ints.copy()
            ints[:4] = offsets
            self._kernel(buf, ints, 0.0, 0.0, 0.0, float(kv))
        self._data: mujoco.MjData | None = None
        self._qvel = self._bias = self._ctrl = self._buf = np.zeros(0)
        self._mv = (self._qvel.data,) * 4

    def bind(self, data: mujoco.MjData) -> None:
        """Bind the state views of ``data`` (done by ``reset``)."""
        self._qvel = data.qvel
        self._bias = data.qfrc_bias
        self._ctrl = data.ctrl
        # The same memory as memoryviews: reading and item writes skip numpy's dispatch.
        self._mv = (data.qvel.data, data.M.data, data.qfrc_bias.data,
                    data.ctrl.data)
        if self._kernel is not None:  # offsets ONE_QVEL, ONE_M, ONE_BIAS, ONE_CTRL
            self._buf, offsets = main_buffer_view(
                data, (data.qvel, data.M, data.qfrc_bias, data.ctrl), writeable=True)
            self._ints[:4] = offsets
        self._data = data  # _buf is its memory: it must live as long

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Reset the command and bind the state views of ``data``."""
        try:
            self.command.reset(model, data)
        except Exception as exc:
            raise law_raised(exc, self.command) from exc
        self.bind(data)

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> Sequence[float]:
        """Write the torque M kv (q'_r - q') + c + g into data.ctrl; return q'_r."""
        if data is not self._data:
            self.bind(data)
        try:
            r = self.command(model, data)
            sized = len(r) == self.command_size
        except Exception as exc:
            raise law_raised(exc, self.command) from exc
        if not sized:
            check_command(self.command, r, self.command_size)
        kv = self.kv
        madr = self._madr
        if madr is not None:  # scalar: any numpy call on 3 numbers costs more
            r0, r1, r2 = r
            if self._kernel is not None and type(r0) is float and type(r1) is float \
                    and type(r2) is float:  # the lines below, compiled
                self._kernel(self._buf, self._ints, r0, r1, r2, kv)
                return r
            qvel, M, bias, ctrl = self._mv
            v0, v1, v2 = qvel.tolist()
            e0 = kv * (r0 - v0)
            e1 = kv * (r1 - v1)
            e2 = kv * (r2 - v2)
            m00, m10, m11, m20, m21, m22 = madr(M.tolist())
            c0, c1, c2 = bias.tolist()
            ctrl[0] = m00 * e0 + m10 * e1 + m20 * e2 + c0
            ctrl[1] = m10 * e0 + m11 * e1 + m21 * e2 + c1
            ctrl[2] = m20 * e0 + m21 * e1 + m22 * e2 + c2
            return r
        else:
            e = self._e
            e[:] = [kv * (a - b) for a, b in zip(r, self._qvel.tolist(), strict=True)]
            mujoco.mj_mulM(model, data, self._tau, e)
            np.add(self._tau, self._bias, out=self._ctrl)
        return r


def _check_actuation(model: mujoco.MjModel) -> None:
    """Raise ValueError unless motor i drives dof i with gear 1, one per dof."""
    if model.nu != model.nv:
        raise ValueError(f"expected one motor per dof, got nu = {model.nu}, nv = {model.nv}")
    for i in range(model.nu):
        jnt = int(model.actuator_trnid[i, 0])
        if int(model.jnt_dofadr[jnt]) != i or model.actuator_gear[i, 0] != 1.0:
            raise ValueError(f"expected actuator {i} to drive dof {i} with gear 1")


def _dense_addresses(model: mujoco.MjModel) -> tuple[int, ...] | None:
    """Indices in data.M of M[i, j], i >= j, row by row; None if one is outside its sparsity."""
    out = []
    for i in range(model.nv):
        start, count = int(model.M_rowadr[i]), int(model.M_rownnz[i])
        cols = model.M_colind[start:start + count].tolist()
        for j in range(i + 1):
            if j not in cols:
                return None
            out.append(start + cols.index(j))
    return tuple(out)


def velocity_loop_torque(M: np.ndarray, bias: np.ndarray, qdot_r: np.ndarray, qdot: np.ndarray,
                         kv: float) -> np.ndarray:
    """Reference torque M kv (q'_r - q') + c + g (n,) in plain numpy."""
    return M @ (kv * (np.asarray(qdot_r) - np.asarray(qdot))) + np.asarray(bias)


class BatchedVelocityLoop:
    """The velocity loop for the nsim episodes of a mujoco.batch.Batch at once.

    tau = M kv (q'_r - q') + c + g per episode, from the batch's sparse ``M`` (the six
    entries of a serial chain's lower triangle, gathered into each episode's full 3x3)
    and ``qfrc_bias`` after the velocity stage, written into the batch's ``ctrl``:
    VelocityLoop's product, summed in its order. ``reference`` is the numpy form, on
    component-major (3, nsim) rows, the three rows of M in one call each; with
    ``kernel`` (the default), ``__call__`` runs its compiled form
    (sim.kernels.velocity_loop: one call, no gather, no temporary), which a test holds
    to the reference to 1e-12.

    Args:
        model: the compiled model (3 dofs of a serial chain, motor i on dof i, gear 1).
        batch: the persistent mujoco.batch.Batch.
        kv: (nsim,) bandwidth of each episode's loop [rad/s].
        kernel: run the compiled kernel (numba) rather than the numpy reference.
    """

    def __init__(self, model: mujoco.MjModel, batch: Batch, kv: np.ndarray, *,
                 kernel: bool = True):
        _check_actuation(model)
        adr = _dense_addresses(model) if model.nv == 3 else None
        if adr is None:
            raise ValueError("the batched velocity loop expects 3 dofs of a serial chain")
        m00, m10, m11, m20, m21, m22 = adr
        # Column j of M (M[0, j], M[1, j], M[2, j]), j = 0, 1, 2, as addresses in data.M.
        self._full = np.array([m00, m10, m20, m10, m11, m21, m20, m21, m22], dtype=np.int64)
        nsim = int(batch.nsim)
        self.kv = np.asarray(kv, dtype=float)  # (nsim,) [rad/s]
        self._MT_rows, self._biasT = batch.bind("M").T, batch.bind("qfrc_bias").T  # (nM, nsim)
        self._qvelT, self._ctrl = batch.bind("qvel").T, batch.bind("ctrl")
        # Component-major buffers (one contiguous row per component).
        self._eT = np.zeros((3, nsim))  # kv (q'_r - q') [rad/s^2, m/s^2]
        self._MT = np.zeros((3, 3, nsim))  # M[i, j] of episode e at [j, i, e]
        self._prod = np.zeros((3, 3, nsim))
        self._tauT = np.zeros((3, nsim))
        self._fields = (batch.bind("qvel"), batch.bind("M"), batch.bind("qfrc_bias"))
        self._kernel = None
        if kernel:
            from sim.kernels.velocity_loop import velocity_loop  # numba, compiled on first use

            self._kernel = velocity_loop

    def __call__(self, qdot_r: np.ndarray) -> None:
        """Write every episode's torque for the commands q'_r (3, nsim) into ctrl."""
        if self._kernel is None:
            self.reference(qdot_r)
        else:
            qvel, M, bias = self._fields
            self._kernel(qdot_r, qvel, M, bias, self.kv, self._full, self._ctrl)

    def reference(self, qdot_r: np.ndarray) -> None:
        """``__call__`` in numpy: the documented form the kernel is held to."""
        e, MT, prod, tau = self._eT, self._MT, self._prod, self._tauT
        np.subtract(qdot_r, self._qvelT, out=e)
        e *= self.kv
        np.take(self._MT_rows, self._full, axis=0, out=MT.reshape(9, -1))  # pragma: no mutate (-2 is -1)
        np.multiply(MT, e[:, None], out=prod)  # M[i, j] e_j at [j, i]
        np.add(prod[0], prod[1], out=tau)
        tau += prod[2]
        tau += self._biasT
        self._ctrl[:] = tau.T
