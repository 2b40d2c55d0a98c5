"""Exercise 3 batched: law (25) across episodes and the loop's three signals.

The law is controllers.constrained_inverse_dynamics.BatchedConstrainedInverseDynamics,
built from each episode's own law. The signals are those of sim.exercises.ex3.exercise's probes:

- ``p`` and ``line_violation``: site ee of the state the step starts from (the batch's
  site_xpos before the step);
- ``normal_force``: efc_force cannot be bound from a batch, so the connect force f
  (world frame, in the robot's plane) comes from qfrc_constraint of the step just
  taken, as in sim.envs.vector: the carriage's slider q1 moves P along a fixed axis a
  and the guide's slider s moves the guide's point along AB (u), so
  qfrc_constraint[q1] = a . f, qfrc_constraint[s] = -u . f, and lambda = n . f. That
  needs qfrc_constraint to hold the connect's force alone: a scenario with joint ranges
  (limit forces) has no batched form.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from controllers.constrained_inverse_dynamics import BatchedConstrainedInverseDynamics
from sim.batched import Signal
from sim.exercises.ex3.exercise import lambda_weights

if TYPE_CHECKING:
    from sim.scenario import Scenario


# Episodes takes a command source (sim.batched.commanded): the command is the torque.
COMMANDS = True


def supports(scenario: Scenario) -> bool:
    """No joint ranges: qfrc_constraint is then the connect's force alone."""
    return not scenario.robot_params.joint_range


def group_key(experiment: Any) -> tuple[Any, ...]:
    """Episodes of one batch run the same timing law and formulas."""
    return (experiment.timing, experiment.printed)


class Episodes:
    """The episodes of one batch, their law and the signals of ex3's probes.

    Args:
        experiments: one sim.exercises.ex3.exercise.Experiment per episode.
        batch: the persistent mujoco.batch.Batch they run in.
        model: the batch's model.
        commands: () -> tau (nsim, 2), the commands from outside (a judge's law process,
            sim.batched.commanded) instead of the exam's law.
    """

    def __init__(self, experiments: Sequence[Any], batch: Any, model: mujoco.MjModel,
                 commands: Callable[[], np.ndarray] | None = None):
        self.law = commands if commands is not None else BatchedConstrainedInverseDynamics(
            model, batch, [e.law for e in experiments])
        self.command_size = int(model.nu)
        self._ctrl = batch.bind("ctrl")
        self._qfrc = batch.bind("qfrc_constraint")
        self._site_xpos = batch.bind("site_xpos")
        self._ee = model.site("ee").id
        normals = np.array([e.model.normal for e in experiments])  # (nsim, 2)
        self._n = normals
        self._B = np.array([e.model.B for e in experiments], dtype=float)  # (nsim, 2) [m]
        w, cols = [], None
        for e, n in zip(experiments, normals, strict=True):
            m = e.robot.model  # lambda = w . qfrc_constraint[[q1, s]], as the env reads it
            lw = lambda_weights(m, m.site("ee").id, (float(n[0]), float(n[1])),
                                int(m.joint("q1").dofadr[0]))
            c = [lw.q1, lw.s]
            if cols not in (None, c):
                raise ValueError("expected the same dofs q1 and s in every episode")
            cols = c
            w.append((lw.w_q1, lw.w_s))
        assert cols is not None
        self._w = np.array(w)  # (nsim, 2)
        self._cols = cols
        self.signals = [Signal("normal_force", (1,), True, self._normal_force),
                        Signal("p", (2,), False, self._p),
                        Signal("line_violation", (1,), False, self._line_violation)]

    def _normal_force(self) -> np.ndarray:
        f = self._qfrc
        w = self._w
        return w[:, 0] * f[:, self._cols[0]] + w[:, 1] * f[:, self._cols[1]]

    def _p(self) -> np.ndarray:
        return self._site_xpos[:, self._ee][:, [0, 2]]

    def _line_violation(self) -> np.ndarray:
        p = self._site_xpos[:, self._ee]
        n, B = self._n, self._B
        return n[:, 0] * (p[:, 0] - B[:, 0]) + n[:, 1] * (p[:, 2] - B[:, 1])

    def reset(self) -> None:
        """Nothing to capture: the law reads the time."""

    def control(self) -> np.ndarray:
        """Tau of every episode (nsim, 2) in actuator order, also written into ctrl."""
        tau = self.law()
        self._ctrl[:] = tau
        return tau
