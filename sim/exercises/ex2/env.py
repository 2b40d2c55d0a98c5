"""testbed/StopToRest-v0: joint torques on the planar 3R arm, exercise 2's task."""

from __future__ import annotations

from operator import mul
from pathlib import Path
from typing import Any

import numpy as np

from sim.environment import TestbedEnv
from sim.scenario import Scenario


class StopToRestEnv(TestbedEnv):
    """Bring the moving 3R arm to rest; exercise 2 of the exam.

    Action: joint torques tau (3,) [N m] within +/- params.tau_max or ``torque_limit``
    (by default as Box(-1, 1, float32), see TestbedEnv).
    Observation (7,): q (3,) [rad], qdot (3,) [rad/s], t [s]; bounds the joint ranges
    (+/- pi where unlimited), +/- ``qdot_max`` and [0, duration + dt]. Units of
    observation_scale="unit": pi, ``qdot_unit``, the scenario's duration.
    Reward: -|qdot|^2 dt (rest as soon as possible; the exam's law reaches it at T).
    Terminated: never by the task; an observation out of its bounds ends the episode
    (info["failure"]). Truncated at the scenario's duration.

    Args:
        scenario: default scenarios/ex2_planar3r.yaml.
        torque_limit: action bound [N m] when the model sets none.
        qdot_max: observation bound on |qdot| [rad/s]; beyond it the episode ends.
        qdot_unit: typical |qdot| [rad/s], the unit of observation_scale="unit".
        **kwargs: TestbedEnv's (action_space, observation_scale, render_mode, overrides).
    """

    default_scenario = "ex2_planar3r.yaml"

    def __init__(self, scenario: str | Path | Scenario | None = None, *, torque_limit: float = 1000.0,
                 qdot_max: float = 50.0, qdot_unit: float = 2.0, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        n = self.model.nu
        if self.model.nq != n or self.model.nv != n:
            raise ValueError(f"StopToRest expects nq = nv = nu, got {self.model.nq}, "
                             f"{self.model.nv}, {n}")
        limit = np.array(self.robot.params.tau_max or (torque_limit,) * n, dtype=np.float64)
        q_lo, q_hi = self.joint_bounds()
        duration = self.scenario.duration
        self._set_spaces(
            command_low=-limit, command_high=limit,
            obs_low=[*q_lo, *[-qdot_max] * n, 0.0],
            obs_high=[*q_hi, *[qdot_max] * n, duration + self.dt],
            obs_unit=[np.pi] * n + [qdot_unit] * n + [duration],
            obs_names=[f"q{i + 1}" for i in range(n)] + [f"qdot{i + 1}" for i in range(n)] + ["t"])
        self._v: list[float] = [0.0] * n

    def _observe(self, t: float) -> list[float]:
        self._v = v = self._qvel.tolist()
        return [*self._qpos.tolist(), *v, t]

    def _outcome(self, t: float) -> tuple[float, bool, dict[str, Any]]:
        v = self._v
        return -sum(map(mul, v, v)) * self.dt, False, {"time": t}
