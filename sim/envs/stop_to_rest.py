"""testbed/StopToRest-v0: joint torques on the planar 3R arm, exercise 2's task."""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.envs.base import TestbedEnv, box


class StopToRestEnv(TestbedEnv):
    """Bring the moving 3R arm to rest; exercise 2 of the exam.

    Action: joint torques tau (3,) [N m], bounded by params.tau_max or ``torque_limit``.
    Observation: (q (3,) [rad], qdot (3,) [rad/s], t [s]).
    Reward: -|qdot|^2 dt (rest as soon as possible; the exam's law reaches it at T).
    Terminated: on a simulation failure (reason in info["failure"]); the time limit
    (max_episode_steps, from the scenario's duration) truncates.

    Args:
        scenario: default scenarios/ex2_planar3r.yaml.
        torque_limit: action bound [N m] when the model sets none.
        qdot_max: observation bound on |qdot| [rad/s]; beyond it the episode ends.
    """

    default_scenario = "ex2_planar3r.yaml"

    def __init__(self, scenario: Any = None, *, torque_limit: float = 1000.0,
                 qdot_max: float = 50.0, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        n = self.model.nu
        limit = self.robot.params.tau_max or (torque_limit,) * n
        self.action_space = box(-np.array(limit), np.array(limit))
        q_lo, q_hi = self.joint_bounds()
        self.observation_space = box([*q_lo, *[-qdot_max] * n, 0.0],
                                     [*q_hi, *[qdot_max] * n, self.scenario.duration + self.dt])

    def _observation(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos, d.qvel, [d.time]])

    def _reward(self, action: np.ndarray) -> float:
        v = self.data.qvel
        return -float(v @ v) * self.dt

    def _terminated(self) -> bool:
        return False
