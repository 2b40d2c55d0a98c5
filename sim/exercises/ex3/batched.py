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

Fast path: ``Episodes.recorder`` writes a step's rows of the run (q, qdot, the command
and these signals; then ctrl, qacc) with one numba kernel before the step and one
after, in place of sim.batched's copies and the signals' reads (``Signal.read``), which
allocate at every step. ``Recording.numpy_before`` and ``numpy_after`` are its numpy
form, the reference (tests: the two agree to 1e-12, and the trajectories of the two
paths too).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from controllers.constrained_inverse_dynamics import BatchedConstrainedInverseDynamics
from sim.batched import Signal
from sim.exercises.ex3.exercise import lambda_weights
from sim.kernels import jit

if TYPE_CHECKING:
    from mujoco.batch import Batch

    from sim.exercises.ex3.exercise import Experiment
    from sim.scenario import Scenario


# Episodes takes a command source (sim.batched.commanded): the command is the torque.
COMMANDS = True


def supports(scenario: Scenario) -> bool:
    """No joint ranges: qfrc_constraint is then the connect's force alone."""
    return not scenario.robot_params.joint_range


def group_key(experiment: Experiment) -> tuple[Any, ...]:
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

    def __init__(self, experiments: Sequence[Any], batch: Batch, model: mujoco.MjModel,
                 commands: Callable[[], np.ndarray] | None = None):
        self.law = commands if commands is not None else BatchedConstrainedInverseDynamics(
            model, batch, [e.law for e in experiments])
        self.command_size = int(model.nu)
        self._batch = batch
        self._ctrl = batch.bind("ctrl")
        self._qfrc = batch.bind("qfrc_constraint")
        self._site_xpos = batch.bind("site_xpos")
        self._ee = model.site("ee").id
        normals = np.array([e.model.normal for e in experiments])  # (nsim, 2)
        self._n = normals
        self._B = np.array([e.model.B for e in experiments], dtype=float)  # (nsim, 2) [m]
        w, cols = [], None
        scratch = mujoco.MjData(model)  # the episodes' models share its sizes (a batch's)
        for e, n in zip(experiments, normals, strict=True):
            m = e.robot.model  # lambda = w . qfrc_constraint[[q1, s]], as the env reads it
            lw = lambda_weights(m, m.site("ee").id, (float(n[0]), float(n[1])),
                                int(m.joint("q1").dofadr[0]), data=scratch)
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

    def recorder(self, Q: np.ndarray, V: np.ndarray, C: np.ndarray, U: np.ndarray,
                 A: np.ndarray, S: dict[str, np.ndarray]) -> Recording:
        """What writes the rows of a run into sim.batched's arrays (rows, nsim, ...)."""
        return Recording(self, Q, V, C, U, A, S)

    def reset(self) -> None:
        """Nothing to capture: the law reads the time."""

    def control(self) -> np.ndarray:
        """Tau of every episode (nsim, 2) in actuator order, also written into ctrl."""
        tau = self.law()
        self._ctrl[:] = tau
        return tau


class Recording:
    """A step's rows of the run, written as sim.batched's copies and the signals' reads do.

    ``before(j, command)`` (the state the step starts from, after the control) writes row
    j of Q, V (qpos, qvel), C (the command) and of the signals ``p`` and
    ``line_violation``; ``after(j)`` (after the step) row j of U (ctrl), A (qacc) and of
    ``normal_force``. The arrays are sim.batched's, step-major (rows, nsim, ...).

    Fast path: with ``compiled`` (the default) each is one call of a numba kernel
    (``_before_kernel``, ``_after_kernel``); ``numpy_before`` and ``numpy_after`` are the
    numpy form, their reference (tests: the two agree to 1e-12).
    """

    def __init__(self, episodes: Episodes, Q: np.ndarray, V: np.ndarray, C: np.ndarray,
                 U: np.ndarray, A: np.ndarray, S: dict[str, np.ndarray], *,
                 compiled: bool = True):
        self._xpos, self._qfrc, self._ctrl = episodes._site_xpos, episodes._qfrc, episodes._ctrl
        self._ep = episodes
        self._Q, self._V, self._C, self._U, self._A = Q, V, C, U, A
        self._P, self._LV, self._NF = S["p"], S["line_violation"], S["normal_force"]
        # qpos, qvel and qacc are the engine's bound fields: the same cached arrays.
        self._qpos = episodes._batch.bind("qpos")
        self._qvel = episodes._batch.bind("qvel")
        self._qacc = episodes._batch.bind("qacc")
        self._cols = np.array(episodes._cols, dtype=np.int64)
        self.compiled = bool(compiled)

    def before(self, j: int, command: np.ndarray) -> None:
        """Row j before the step: q, qdot, the command, p and the line's violation."""
        if not self.compiled:
            self.numpy_before(j, command)
            return
        ep = self._ep
        _before_kernel(j, self._qpos, self._qvel, command, self._xpos, ep._ee, ep._n, ep._B,
                       self._Q, self._V, self._C, self._P, self._LV)

    def after(self, j: int) -> None:
        """Row j after the step: ctrl, qacc and the normal force of the step taken."""
        if not self.compiled:
            self.numpy_after(j)
            return
        _after_kernel(j, self._ctrl, self._qacc, self._qfrc, self._cols, self._ep._w,
                      self._U, self._A, self._NF)

    def numpy_before(self, j: int, command: np.ndarray) -> None:
        """``before`` as numpy copies and Episodes' signal reads: the kernel's reference."""
        ep = self._ep
        self._Q[j] = self._qpos
        self._V[j] = self._qvel
        self._C[j] = command
        self._P[j] = ep._p()
        self._LV[j, :, 0] = ep._line_violation()

    def numpy_after(self, j: int) -> None:
        """``after`` as numpy copies and Episodes' signal read: the kernel's reference."""
        self._U[j] = self._ctrl
        self._A[j] = self._qacc
        self._NF[j, :, 0] = self._ep._normal_force()


@jit
def _before_kernel(j: int, qpos: np.ndarray, qvel: np.ndarray, command: np.ndarray,
                   site_xpos: np.ndarray, ee: int, n: np.ndarray, B: np.ndarray,
                   Q: np.ndarray, V: np.ndarray, C: np.ndarray, P: np.ndarray,
                   LV: np.ndarray) -> None:
    """Row j of Q, V, C, P (site ee's world x, z) and LV (n . (p - B)), episode by episode.

    The expressions of Episodes._p and _line_violation, in their order.
    """
    for e in range(Q.shape[1]):
        for k in range(Q.shape[2]):
            Q[j, e, k] = qpos[e, k]
        for k in range(V.shape[2]):
            V[j, e, k] = qvel[e, k]
        for k in range(C.shape[2]):
            C[j, e, k] = command[e, k]
        px, pz = site_xpos[e, ee, 0], site_xpos[e, ee, 2]
        P[j, e, 0] = px
        P[j, e, 1] = pz
        LV[j, e, 0] = n[e, 0] * (px - B[e, 0]) + n[e, 1] * (pz - B[e, 1])


@jit
def _after_kernel(j: int, ctrl: np.ndarray, qacc: np.ndarray, qfrc: np.ndarray,
                  cols: np.ndarray, w: np.ndarray, U: np.ndarray, A: np.ndarray,
                  NF: np.ndarray) -> None:
    """Row j of U, A and NF (lambda = w . qfrc_constraint[cols]), episode by episode.

    The expression of Episodes._normal_force.
    """
    c0, c1 = cols[0], cols[1]
    for e in range(U.shape[1]):
        for k in range(U.shape[2]):
            U[j, e, k] = ctrl[e, k]
        for k in range(A.shape[2]):
            A[j, e, k] = qacc[e, k]
        NF[j, e, 0] = w[e, 0] * qfrc[e, c0] + w[e, 1] * qfrc[e, c1]
