"""testbed/StopToRest-v0, N episodes at a time on mujoco.batch (sim.envs.vector)."""

from __future__ import annotations

import numpy as np

from sim.envs.vector import NONE, TestbedVectorEnv
from sim.exercises.ex2.env import StopToRestEnv


class StopToRestVectorEnv(TestbedVectorEnv):
    """testbed/StopToRest-v0, N at a time (see StopToRestEnv)."""

    env_class = StopToRestEnv
    stage = NONE  # q, qdot and t are state: nothing derived is read

    def _observe(self) -> np.ndarray:
        return np.concatenate([self.qpos, self.qvel, self.time[:, None]], axis=1)

    def _reward(self, obs: np.ndarray) -> np.ndarray:
        v = self.qvel
        r = np.einsum("ij,ij->i", v, v)
        return np.multiply(r, -self.proto.dt, out=r)


