"""testbed/TwoRTracking-v0: joint torques on the 2R, rewarded for tracking the reference."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sim.exercises.ex2.env import StopToRestEnv

SCENARIO = Path(__file__).resolve().parent / "scenarios" / "tracking.yaml"


class TrackingEnv(StopToRestEnv):
    """The testbed's torque environment (q, qdot, t observed) on the tracking exercise.

    Reward: -|q_d(t) - q|^2 dt; the reference law reaches the reference exponentially.
    """

    default_scenario = str(SCENARIO)

    def __init__(self, scenario: Any = None, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        from testbed_2r.exercise import desired

        self._desired = desired
        self._ref = self.experiment.reference

    def _reward(self) -> float:
        q_d = self._desired(self._ref, np.array([self.data.time]))[0][0]
        e = q_d - self.data.qpos
        return -float(e @ e) * self.dt
