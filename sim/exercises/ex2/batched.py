"""Exercise 2 batched: the state-to-rest law across episodes (BatchedStopToRest).

Each episode's T (T' = k T with ``scale_time``) and qdot0 are those its own law takes
at reset; the command is the torque, written into ctrl. The exercise records no
signals.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from controllers.stop_to_rest import BatchedStopToRest
from sim.batched import Signal


def supports(scenario: Any) -> bool:
    """Every scenario of exercise 2 has a batched form."""
    return True


def group_key(experiment: Any) -> tuple[Any, ...]:
    """Episodes of one batch run the same formulas."""
    return (experiment.law.formulas,)


class Episodes:
    """The episodes of one batch and their law.

    Args:
        experiments: one sim.exercises.ex2.exercise.Experiment per episode.
        batch: the persistent mujoco.batch.Batch they run in.
        model: the batch's model.
    """

    signals: list[Signal] = []

    def __init__(self, experiments: Sequence[Any], batch: Any, model: mujoco.MjModel):
        # Each law's reset takes qdot0 (and T' of (16)): run it on its initial state.
        scratch: dict[int, mujoco.MjData] = {}
        for e in experiments:
            m = e.robot.model
            d = scratch.setdefault(id(m), mujoco.MjData(m))
            d.time = 0.0
            d.qvel[:] = e.qdot0
            e.law.reset(m, d)
        qdot0 = np.array([e.law.qdot0 for e in experiments])
        T = np.array([e.law.T for e in experiments])
        self.law = BatchedStopToRest(model, qdot0, T, formulas=experiments[0].law.formulas)
        self.command_size = int(model.nu)
        self._time, self._M = batch.bind("time"), batch.bind("M")
        self._bias, self._ctrl = batch.bind("qfrc_bias"), batch.bind("ctrl")
        self._tau = np.zeros((len(experiments), model.nv))

    def reset(self) -> None:
        """Nothing to capture: qdot0 and T are set."""

    def control(self) -> np.ndarray:
        """Tau of every episode (nsim, nv), also written into ctrl."""
        self.law(self._time, self._M, self._bias, self._tau)
        self._ctrl[:] = self._tau
        return self._tau
