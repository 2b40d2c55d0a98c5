"""Exercise 1 batched: law [i] or [ii] and the velocity loop across episodes.

The laws are controllers.min_energy_velocity.BatchedMinEnergyVelocity and
controllers.obstacle_avoidance.BatchedObstacleAvoidance, built from each episode's own
law (its p'_d, gains, obstacle); the torques come from
sim.actuation.BatchedVelocityLoop. The recorded signals are the loop's
diagnostic probes (sim.exercises.ex1.exercise.DIAGNOSTICS), read from the batched law's
attributes of the same names.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from controllers.min_energy_velocity import BatchedMinEnergyVelocity
from controllers.obstacle_avoidance import BatchedObstacleAvoidance
from sim.actuation import BatchedVelocityLoop
from sim.batched import Signal
from sim.exercises.ex1.exercise import DIAGNOSTICS

if TYPE_CHECKING:
    from mujoco.batch import Batch

    from sim.exercises.ex1.exercise import Experiment
    from sim.scenario import Scenario


def supports(scenario: Scenario) -> bool:
    """Every scenario of exercise 1 has a batched form."""
    return True


def group_key(experiment: Experiment) -> tuple[Any, ...]:
    """Episodes of one batch run the same law ([i] or [ii])."""
    return (experiment.avoid,)


class Episodes:
    """The episodes of one batch: the law, its velocity loop, and the signals.

    Args:
        experiments: one sim.exercises.ex1.exercise.Experiment per episode.
        batch: the persistent mujoco.batch.Batch they run in.
        model: the batch's model.
    """

    def __init__(self, experiments: Sequence[Any], batch: Batch, model: mujoco.MjModel):
        laws = [e.law for e in experiments]
        self.law: BatchedMinEnergyVelocity
        if experiments[0].avoid:
            self.law = BatchedObstacleAvoidance(model, batch, laws,
                                                [e.robot.model for e in experiments])
        else:
            self.law = BatchedMinEnergyVelocity(model, batch, laws)
        self.loop = BatchedVelocityLoop(model, batch, np.array([e.controller.kv
                                                                for e in experiments]))
        self.command_size = int(model.nv)
        paths = {name: path for name, path, _ in DIAGNOSTICS}
        self.signals = [Signal(p.name, p.shape, False, self._reader(paths[p.name]))
                        for p in experiments[0].probes]

    def _reader(self, path: str) -> Any:
        """The read of one diagnostic: the batched law's array, looked up once.

        The batched laws write their diagnostics in place, into buffers made when they
        are built (their docstrings), so the array is found here and the step only hands
        it to the recording, which casts it (a flag to float) as it copies the row.
        """
        *owners, attr = path.split(".")
        obj: Any = self.law
        for o in owners:
            obj = getattr(obj, o)
        values = getattr(obj, attr)
        if not isinstance(values, np.ndarray):
            raise TypeError(f"expected the batched law's {path} to be an array, got "
                            f"{type(values).__name__}")

        def read() -> np.ndarray:
            return values

        return read

    def reset(self) -> None:
        """At t = 0, after mj_forward: each law starts its line here."""
        self.law.reset()

    def control(self) -> np.ndarray:
        """q'_r of every episode (nsim, nv); writes the velocity loop's torques into ctrl."""
        r = self.law()  # (nv, nsim)
        self.loop(r)
        return r.T
