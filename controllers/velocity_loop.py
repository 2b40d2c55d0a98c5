"""Low-level joint velocity loop that realizes a command q'_r on the simulated robot.

Computed torque on the velocity error::

    tau = M(q) kv (q'_r - q') + c(q, q') + g(q),

so that, with the model exact and no limit active, M q'' + c + g = tau gives
q'' = kv (q'_r - q'): every joint follows its command as a first-order system of
bandwidth kv [rad/s] (time constant 1/kv), decoupled. With the explicit Euler step h of
MuJoCo the discrete response is q'_{k+1} = q'_k + h kv (q'_r - q'_k), stable for
h kv < 2 and without overshoot for h kv <= 1.

c + g is MuJoCo's qfrc_bias and M x is mj_mulM, both of the state mj_step1 computed.
The actuator limits (params.tau_max) are the motors' ctrlrange: MuJoCo clamps the
torque there, and the response is then slower than first order.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np


class VelocityCommand(Protocol):
    """A high-level law returning a joint velocity command q'_r (nv floats)."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Capture what the law needs at t = 0."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """The command q'_r of the current state."""


class VelocityLoop:
    """The sim.loop.Controller: a velocity command plus the computed-torque loop.

    Args:
        model: the compiled model; motor i must drive dof i with gear 1.
        command: the high-level law (e.g. MinEnergyVelocity).
        kv: bandwidth of each joint's velocity response [rad/s].
    """

    def __init__(self, model: mujoco.MjModel, command: VelocityCommand, *, kv: float):
        if kv <= 0:
            raise ValueError(f"expected kv > 0, got {kv}")
        if model.nu != model.nv:
            raise ValueError(f"expected one motor per dof, got nu = {model.nu}, nv = {model.nv}")
        for i in range(model.nu):
            jnt = int(model.actuator_trnid[i, 0])
            if int(model.jnt_dofadr[jnt]) != i or model.actuator_gear[i, 0] != 1.0:
                raise ValueError(f"expected actuator {i} to drive dof {i} with gear 1")
        self.command = command
        self.kv = float(kv)  # [rad/s]
        self._e = np.zeros(model.nv)  # (nv,) kv (q'_r - q') [rad/s^2, m/s^2]
        self._three = model.nv == 3
        self._tau = np.zeros(model.nv)  # (nv,) M kv (q'_r - q')
        self._qvel = np.zeros(model.nv)
        self._bias = np.zeros(model.nv)
        self._ctrl = np.zeros(model.nu)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Reset the command and bind the state views of ``data``."""
        self.command.reset(model, data)
        self._qvel = data.qvel
        self._bias = data.qfrc_bias
        self._ctrl = data.ctrl

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write the torque M kv (q'_r - q') + c + g into data.ctrl."""
        r = self.command(model, data)
        v = self._qvel.tolist()
        kv = self.kv
        e = self._e
        if self._three:  # unrolled: item writes beat any vectorized call on 3 numbers
            e[0] = kv * (r[0] - v[0])
            e[1] = kv * (r[1] - v[1])
            e[2] = kv * (r[2] - v[2])
        else:
            e[:] = [kv * (a - b) for a, b in zip(r, v, strict=True)]
        mujoco.mj_mulM(model, data, self._tau, e)
        np.add(self._tau, self._bias, out=self._ctrl)


def velocity_loop_torque(M: np.ndarray, bias: np.ndarray, qdot_r: np.ndarray, qdot: np.ndarray,
                         kv: float) -> np.ndarray:
    """Reference torque M kv (q'_r - q') + c + g (n,) in plain numpy."""
    return M @ (kv * (np.asarray(qdot_r) - np.asarray(qdot))) + np.asarray(bias)
