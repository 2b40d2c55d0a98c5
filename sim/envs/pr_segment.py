"""testbed/PRSegment-v0: joint torques for the PR held on segment AB, exercise 3's task."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from sim.envs.base import TestbedEnv, box
from sim.exercises.ex3 import NormalForce


class PRSegmentEnv(TestbedEnv):
    """Drive P from A to B along the segment, without pushing on it.

    Action: joint force/torque tau (2,) [N, N m], bounded by params.tau_max or
    ``torque_limit``.
    Observation (6,): q (2,) [m, rad], qdot (2,) [m/s, rad/s], s the distance of P
    from A along AB [m], lambda the force the line exerted on P along its normal in the
    last step [N].
    Reward per control period: the progress of s towards B minus
    ``force_penalty * |lambda| * dt``.
    Terminated: P at B at rest (|s - |AB|| < goal_tol and |qdot| < goal_tol), or a
    simulation failure (info["failure"]). Truncated at the scenario's duration.

    Args:
        scenario: default scenarios/ex3.yaml (any pr_segment scenario).
        torque_limit: action bound [N, N m] when the model sets none.
        force_penalty: weight of |lambda| in the reward [1/(N s)].
        goal_tol: distance [m] and speed [m/s, rad/s] at which P counts as at rest at B.
        qdot_max, force_max: observation bounds; beyond them the episode ends.
    """

    default_scenario = "ex3.yaml"

    def __init__(self, scenario: Any = None, *, torque_limit: float = 2000.0,
                 force_penalty: float = 1e-3, goal_tol: float = 1e-3, qdot_max: float = 50.0,
                 force_max: float = 1e5, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        if self.robot.name != "pr_segment":
            raise ValueError("PRSegment needs a pr_segment scenario")
        m = self.model
        p = self.robot.params
        self.length = float(np.hypot(p.B[0] - p.A[0], p.B[1] - p.A[1]))  # |AB| [m]
        self._u = ((p.B[0] - p.A[0]) / self.length, (p.B[1] - p.A[1]) / self.length)
        self._normal = NormalForce(m, self.experiment.model)
        self._lam = np.zeros(1)
        self._site = m.site("ee").id
        q_adr = [int(m.joint(j).qposadr[0]) for j in self.robot.joints]
        v_adr = [int(m.joint(j).dofadr[0]) for j in self.robot.joints]
        if q_adr != [0, 1] or v_adr != [0, 1]:
            raise ValueError("PRSegment expects the robot's joints q1, q2 first in qpos and qvel")
        self._robot_q = self._robot_v = slice(0, 2)
        self.force_penalty = float(force_penalty)
        self.goal_tol = float(goal_tol)
        limit = p.tau_max or (torque_limit, torque_limit)
        self.action_space = box(-np.array(limit), np.array(limit))
        reach = p.L + max(abs(p.A[1]), abs(p.B[1])) + 10.0
        self.observation_space = box([-reach, -np.pi, -qdot_max, -qdot_max, -reach, -force_max],
                                     [reach, np.pi, qdot_max, qdot_max, reach, force_max])
        self._ee = self.data.site_xpos[self._site]  # live (3,) view of P
        self._s_prev = self._s_now = 0.0  # s before and after the last step [m]
        self._obs = np.zeros(6)

    def _after_step2(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._normal(model, data, self._lam)

    def _s(self) -> float:
        x, _, z = self._ee.tolist()
        a = self.robot.params.A
        return (x - a[0]) * self._u[0] + (z - a[1]) * self._u[1]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start at A at rest (the inverse kinematics of exercise 3)."""
        self._lam[0] = 0.0
        return super().reset(seed=seed, options=options)

    def _advance(self) -> None:
        self._s_prev = self._s_now
        self.sim.step(self.command, self._after_step2)

    def _observation(self) -> np.ndarray:
        d, obs = self.data, self._obs
        self._s_now = s = self._s()
        obs[0:2] = d.qpos[self._robot_q]
        obs[2:4] = d.qvel[self._robot_v]
        obs[4] = s
        obs[5] = self._lam[0]
        return obs.copy()

    def _reward(self, action: np.ndarray) -> float:
        return (self._s_now - self._s_prev) - self.force_penalty * abs(float(self._lam[0])) * self.dt

    def _terminated(self) -> bool:
        if abs(self._s_now - self.length) >= self.goal_tol:
            return False
        return bool(np.abs(self.data.qvel[self._robot_v]).max() < self.goal_tol)
