"""testbed/RPRVelocity-v0: a joint velocity command for the RPR, exercise 1's task."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from controllers.obstacle_avoidance import ObstacleAvoidance
from sim.actuation import VelocityLoop
from sim.environment import TestbedEnv
from sim.scenario import Scenario


class _ActionVelocity:
    """The high-level command of the velocity loop: the agent's last action."""

    def __init__(self, n: int):
        self.value: list[float] = [0.0] * n

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Nothing to capture."""

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[float]:
        """The commanded joint velocity q'_r (3,)."""
        return self.value


class RPRVelocityEnv(TestbedEnv):
    """Follow the line p_d(t) = p(0) + pdot_d t with P, keeping the body off the obstacle.

    Action: the high-level joint velocity command q'_r (3,) [rad/s, m/s, rad/s], within
    +/- ``qdot_max`` (by default as Box(-1, 1, float32), see TestbedEnv); the scenario's
    computed-torque velocity loop (bandwidth controller.kv, motor limits params.tau_max)
    realizes it, as in ``testbed run``.
    Observation (11,): q (3,), qdot (3,), p (2,) [m], p_d - p (2,) [m], clearance H_obs
    of the links as thin rods [m] (signed; the obstacle far away without one). Units
    of observation_scale="unit": pi, l2, pi; ``qdot_max``; the reach l1 + l2 + l3 (p
    and H_obs); ``error_unit`` (p_d - p).
    Reward: -(|p_d - p| + collision_penalty * [H_obs <= 0]) per control period.
    Terminated: the body touches the obstacle (info["collision"]), or an observation
    out of its bounds (info["failure"]). Truncated at the scenario's duration.

    Args:
        scenario: default scenarios/ex1_avoid_ii.yaml (any rpr scenario with a task).
        qdot_max: (3,) bound of the action [rad/s, m/s, rad/s].
        qdot_obs_max: bound of |qdot| in the observation; beyond it the episode ends.
        collision_penalty: reward penalty while the body overlaps the obstacle.
        error_unit: typical |p_d - p| [m], the unit of observation_scale="unit".
        **kwargs: TestbedEnv's (action_space, observation_scale, render_mode, overrides).
    """

    default_scenario = "ex1_avoid_ii.yaml"

    def __init__(self, scenario: str | Path | Scenario | None = None, *, qdot_max: Any = (5.0, 2.0, 5.0),
                 qdot_obs_max: float = 50.0, collision_penalty: float = 10.0,
                 error_unit: float = 0.1, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        if self.scenario.section("task") is None:
            raise ValueError("RPRVelocity needs an exercise 1 scenario with a task (pdot_d)")
        kv = getattr(self.scenario.controller, "kv", None)
        if kv is None:
            raise ValueError("RPRVelocity needs an exercise 1 controller (its kv sets the loop)")
        self.action_target = _ActionVelocity(self.model.nv)
        self.command = VelocityLoop(self.model, self.action_target, kv=kv)
        self.pdot_d = np.array(self.scenario.task.pdot_d)
        obstacle = self.scenario.section("obstacle")
        self.obstacle = obstacle
        self.collision_penalty = float(collision_penalty)
        p = self.robot.params
        reach = p.l1 + p.l2 + p.l3
        vmax = np.asarray(qdot_max, dtype=np.float64)
        lo, hi = self.joint_bounds()
        big = 10.0 * reach + (np.abs(obstacle.center).max() if obstacle else 0.0)
        self._set_spaces(
            command_low=-vmax, command_high=vmax,
            obs_low=[*lo, *[-qdot_obs_max] * 3, -reach, -reach, -big, -big, -big],
            obs_high=[*hi, *[qdot_obs_max] * 3, reach, reach, big, big, big],
            obs_unit=[np.pi, p.l2, np.pi, *vmax.tolist(), reach, reach, error_unit, error_unit,
                      reach],
            obs_names=["q1", "q2", "q3", "qdot1", "qdot2", "qdot3", "px", "py", "ex", "ey", "H_obs"])
        self._h_far = float(big)  # H_obs without an obstacle [m]
        self._site = self.model.site("ee").id
        self._ee = self.data.site_xpos[self._site].data  # live (3,) view of P
        self._p0 = (0.0, 0.0)
        self._pdot = (float(self.pdot_d[0]), float(self.pdot_d[1]))
        self._e = (0.0, 0.0)  # p_d - p after the last step [m]
        self._h = math.inf
        # The clearance of law [ii] (links as MuJoCo's capsule axes, eq. (7)), as a measure.
        self._rods = None if obstacle is None else ObstacleAvoidance(
            self.model, pdot_d=tuple(self.pdot_d), center=obstacle.center,
            radius=obstacle.radius, alpha=0.0)
        if self._rods is not None:
            self._rods.bind(self.data)  # the views its clearance() reads, of this env's data

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start at the scenario's state; the line starts at P(0)."""
        super().reset(seed=seed, options=options)  # binds the velocity loop, runs mj_forward
        x, y, _ = self._ee.tolist()
        self._p0 = (x, y)
        t = self.data.time
        return self.observation_of(self._observe(t)), self._info(t)

    def _observe(self, t: float) -> list[float]:
        x, y, _ = self._ee.tolist()
        (x0, y0), (vx, vy) = self._p0, self._pdot
        self._e = e = (x0 + vx * t - x, y0 + vy * t - y)
        self._h = h = self._h_far if self._rods is None else self._rods.clearance()
        return [*self._qpos.tolist(), *self._qvel.tolist(), x, y, e[0], e[1], h]

    def _outcome(self, t: float) -> tuple[float, bool, dict[str, Any]]:
        e0, e1 = self._e
        h = self._h
        hit = h <= 0.0
        reward = -(math.hypot(e0, e1) + (self.collision_penalty if hit else 0.0))
        return reward, hit, {"time": t, "collision": hit, "clearance": h}

    def _info(self, t: float) -> dict[str, Any]:
        return {"time": t, "collision": self._h <= 0.0, "clearance": self._h}
