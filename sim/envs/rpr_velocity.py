"""testbed/RPRVelocity-v0: a joint velocity command for the RPR, exercise 1's task."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from controllers.obstacle_avoidance import ObstacleAvoidance
from controllers.velocity_loop import VelocityLoop
from sim.envs.base import TestbedEnv, box


class _ActionVelocity:
    """The high-level command of the velocity loop: the agent's last action."""

    def __init__(self, n: int):
        self.value = np.zeros(n)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Nothing to capture."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, ...]:
        """The commanded joint velocity q'_r (3,)."""
        return tuple(self.value.tolist())


class RPRVelocityEnv(TestbedEnv):
    """Follow the line p_d(t) = p(0) + pdot_d t with P, keeping the body off the obstacle.

    Action: the high-level joint velocity command q'_r (3,) [rad/s, m/s, rad/s], within
    +/- ``qdot_max``; the scenario's computed-torque velocity loop (bandwidth
    controller.kv, motor limits params.tau_max) realizes it, as in ``testbed run``.
    Observation (11,): q (3,), qdot (3,), p (2,) [m], p_d - p (2,) [m], clearance H_obs
    of the links as thin rods [m] (signed; the obstacle far away without one).
    Reward: -(|p_d - p| + collision_penalty * [H_obs <= 0]) per control period.
    Terminated: the body touches the obstacle (info["collision"]), or a simulation
    failure (info["failure"]). Truncated at the scenario's duration.

    Args:
        scenario: default scenarios/ex1_avoid_ii.yaml (any rpr scenario with a task).
        qdot_max: (3,) bound of the action [rad/s, m/s, rad/s].
        qdot_obs_max: bound of |qdot| in the observation; beyond it the episode ends.
        collision_penalty: reward penalty while the body overlaps the obstacle.
    """

    default_scenario = "ex1_avoid_ii.yaml"

    def __init__(self, scenario: Any = None, *, qdot_max: Any = (5.0, 2.0, 5.0),
                 qdot_obs_max: float = 50.0, collision_penalty: float = 10.0, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        if self.robot.name != "rpr" or self.scenario.task is None:
            raise ValueError("RPRVelocity needs an rpr scenario with a task (pdot_d)")
        kv = getattr(self.scenario.controller, "kv", None)
        if kv is None:
            raise ValueError("RPRVelocity needs an exercise 1 controller (its kv sets the loop)")
        self._command = _ActionVelocity(self.model.nv)
        self.command = VelocityLoop(self.model, self._command, kv=kv)
        self.pdot_d = np.array(self.scenario.task.pdot_d)
        obstacle = self.scenario.obstacle
        self.obstacle = obstacle
        self.collision_penalty = float(collision_penalty)
        p = self.robot.params
        reach = p.l1 + p.l2 + p.l3
        vmax = np.asarray(qdot_max, dtype=np.float64)
        self.action_space = box(-vmax, vmax)
        lo, hi = self.joint_bounds()
        big = 10.0 * reach + (np.abs(obstacle.center).max() if obstacle else 0.0)
        self.observation_space = box(
            [*lo, *[-qdot_obs_max] * 3, -reach, -reach, -big, -big, -big],
            [*hi, *[qdot_obs_max] * 3, reach, reach, big, big, big])
        self._site = self.model.site("ee").id
        self._p0 = np.zeros(2)
        self._h = np.inf
        # The clearance of law [ii] (links as MuJoCo's capsule axes, eq. (7)), as a measure.
        self._rods = None if obstacle is None else ObstacleAvoidance(
            self.model, pdot_d=tuple(self.pdot_d), center=obstacle.center,
            radius=obstacle.radius, alpha=0.0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start at the scenario's state; the line starts at P(0)."""
        obs, info = super().reset(seed=seed, options=options)
        self._p0 = self.data.site_xpos[self._site, :2].copy()
        return self._observation(), info

    def _clearance(self) -> float:
        if self._rods is None:
            return float(self.observation_space.high[-1])
        return float(self._rods.clearance_of(self.data)[0])

    def _observation(self) -> np.ndarray:
        d = self.data
        p = d.site_xpos[self._site, :2]
        p_d = self._p0 + self.pdot_d * d.time
        self._h = self._clearance()
        return np.concatenate([d.qpos, d.qvel, p, p_d - p, [self._h]])

    def _reward(self, action: np.ndarray) -> float:
        d = self.data
        e = self._p0 + self.pdot_d * d.time - d.site_xpos[self._site, :2]
        return -(float(np.hypot(e[0], e[1])) + self.collision_penalty * (self._h <= 0.0))

    def _terminated(self) -> bool:
        return self._h <= 0.0

    def _apply_action(self, action: np.ndarray) -> None:
        self._command.value[:] = action

    def _info(self) -> dict[str, Any]:
        return {**super()._info(), "collision": bool(self._h <= 0.0), "clearance": self._h}
