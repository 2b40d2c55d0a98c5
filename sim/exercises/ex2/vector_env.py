"""testbed/StopToRest-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import numpy as np

from sim.envs.vector import NONE, TestbedVectorEnv
from sim.exercises.ex2.env import StopToRestEnv


class StopToRestVectorEnv(TestbedVectorEnv):
    """testbed/StopToRest-v0, N at a time (see StopToRestEnv).

    The observation (q, qdot, t) is the integration state (t, q, qdot) reordered: one
    take from the batch's state rows. The reward -|qdot|^2 dt is one square and one
    matrix-vector product with (-dt, ..., -dt).
    """

    env_class = StopToRestEnv
    proto: StopToRestEnv
    stage = NONE  # q, qdot and t are state: nothing derived is read

    def _bind(self) -> None:
        m, n = self.model, self.num_envs
        t = self.time.ctypes.data - self.state.ctypes.data  # byte offsets in a state row
        q = self.qpos.ctypes.data - self.state.ctypes.data
        v = self.qvel.ctypes.data - self.state.ctypes.data
        size = self.state.itemsize
        # (no,) the state's columns of q, qdot and t.
        self._columns = np.array([*range(q // size, q // size + m.nq),
                                  *range(v // size, v // size + m.nv), t // size])
        self._obs = np.zeros((n, m.nq + m.nv + 1))  # (N, no) q, qdot, t
        self._v = self._obs[:, m.nq:m.nq + m.nv]  # (N, nv) qdot, a view of it
        self._v2 = np.zeros((n, m.nv))  # (N, nv) qdot^2 [rad^2/s^2]
        self._w = np.full(m.nv, -self.proto.dt)  # (nv,) -dt [s]

    def _observe(self) -> np.ndarray:
        return np.take(self.state, self._columns, axis=1, out=self._obs)

    def _outcome(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        np.square(self._v, out=self._v2)
        return self._v2.dot(self._w), np.zeros(self.num_envs, dtype=bool)
