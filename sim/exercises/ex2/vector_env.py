"""testbed/StopToRest-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import numpy as np

from sim.envs.vector import NONE, TestbedVectorEnv
from sim.exercises.ex2.env import StopToRestEnv


class StopToRestVectorEnv(TestbedVectorEnv):
    """testbed/StopToRest-v0, N at a time (see StopToRestEnv).

    The observation (q, qdot, t) is the integration state (t, q, qdot) reordered: two
    copies from the batch's state rows. The reward -|qdot|^2 dt is one square and one
    matrix-vector product with (-dt, ..., -dt).
    """

    env_class = StopToRestEnv
    proto: StopToRestEnv
    stage = NONE  # q, qdot and t are state: nothing derived is read

    def _bind(self) -> None:
        m, n = self.model, self.num_envs
        # q and qdot: adjacent in the state rows (mjSTATE_QPOS, then mjSTATE_QVEL).
        size = self.state.itemsize
        q = (self.qpos.ctypes.data - self.state.ctypes.data) // size
        if (self.qvel.ctypes.data - self.qpos.ctypes.data) // size != m.nq:
            raise ValueError("the StopToRest vector env expects qvel right after qpos in the state")
        self._state_qv = self.state[:, q:q + m.nq + m.nv]
        self._obs = np.zeros((n, m.nq + m.nv + 1))  # (N, no) q, qdot, t
        self._qv, self._t = self._obs[:, :-1], self._obs[:, -1]
        self._v = self._obs[:, m.nq:m.nq + m.nv]  # (N, nv) qdot, a view of it
        self._v2 = np.zeros((n, m.nv))  # (N, nv) qdot^2 [rad^2/s^2]
        self._w = np.full(m.nv, -self.proto.dt)  # (nv,) -dt [s]

    def _observe(self) -> np.ndarray:
        np.copyto(self._qv, self._state_qv)
        np.copyto(self._t, self.time)
        return self._obs

    def _outcome(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        np.square(self._v, out=self._v2)
        return self._v2.dot(self._w), np.zeros(self.num_envs, dtype=bool), False
