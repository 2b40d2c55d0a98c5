"""The reference computed-torque law of the tracking exercise (the sim.law contract)."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np


class ComputedTorque:
    """tau = M (qddot_d + kd edot + kp e) + c + g, with M and c + g from MuJoCo."""

    def __init__(self, model: mujoco.MjModel, setup: dict[str, Any]):
        ref, cfg = setup["reference"], setup["controller"]
        self.kp, self.kd = float(cfg["kp"]), float(cfg["kd"])
        self.offset = np.array(ref["offset"], float)
        self.amplitude = np.array(ref["amplitude"], float)
        self.w = 2 * math.pi * np.array(ref["frequency"], float)
        n = model.nv
        self._M = np.zeros((n, n))
        self._tau = np.zeros(n)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Nothing to reset: the law has no state."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """The torques at the current state (M factorized and qfrc_bias by mj_step1)."""
        s, c = np.sin(self.w * data.time), np.cos(self.w * data.time)
        q_d = self.offset + self.amplitude * s
        qd_dot = self.amplitude * self.w * c
        qd_ddot = -self.amplitude * self.w**2 * s
        u = qd_ddot + self.kd * (qd_dot - data.qvel) + self.kp * (q_d - data.qpos)
        mujoco.mj_fullM(model, data, self._M)
        np.matmul(self._M, u, out=self._tau)
        self._tau += data.qfrc_bias
        return self._tau
