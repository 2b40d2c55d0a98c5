"""Exercise 2 batched: the state-to-rest law across episodes (BatchedStopToRest).

Each episode's T (T' = k T with ``scale_time``) and qdot0 are those its own law takes
at reset; the command is the torque, written into ctrl. The exercise records no
signals. ``Summaries`` accumulates the checks' Summary of each episode step by step, for
sim.batched's summaries-only mode (a sweep of many long episodes keeps no trajectory).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from controllers.stop_to_rest import BatchedStopToRest
from sim.batched import Signal
from sim.exercises.ex2.exercise import Summary
from sim.kernels import jit
from sim.scenario import Scenario

if TYPE_CHECKING:
    from mujoco.batch import Batch

    from sim.exercises.ex2.exercise import Experiment

# Episodes takes a command source (sim.batched.commanded): the command is the torque.
COMMANDS = True


def supports(scenario: Scenario) -> bool:
    """Every scenario of exercise 2 has a batched form."""
    return True


def group_key(experiment: Experiment) -> tuple[Any, ...]:
    """Episodes of one batch run the same formulas."""
    return (experiment.law.formulas,)


class Episodes:
    """The episodes of one batch and their law.

    Args:
        experiments: one sim.exercises.ex2.exercise.Experiment per episode.
        batch: the persistent mujoco.batch.Batch they run in.
        model: the batch's model.
        commands: () -> tau (nsim, nv), the commands from outside (a judge's law process,
            sim.batched.commanded) instead of the exam's law.
    """

    signals: list[Signal] = []

    def __init__(self, experiments: Sequence[Any], batch: Batch, model: mujoco.MjModel,
                 commands: Callable[[], np.ndarray] | None = None):
        self.command_size = int(model.nu)
        self._ctrl = batch.bind("ctrl")
        self._commands = commands
        if commands is not None:
            return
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
        self._time, self._M = batch.bind("time"), batch.bind("M")
        self._bias = batch.bind("qfrc_bias")
        self._tau = np.zeros((len(experiments), model.nv))

    def reset(self) -> None:
        """Nothing to capture: qdot0 and T are set."""

    def control(self) -> np.ndarray:
        """Tau of every episode (nsim, nv), also written into ctrl."""
        if self._commands is not None:
            tau = self._commands()
            self._ctrl[:] = tau
            return tau
        self.law(self._time, self._M, self._bias, self._tau)
        self._ctrl[:] = self._tau
        return self._tau


def summarizes(scenario: Scenario, keys: tuple[str, ...], *, defaults: bool) -> bool:
    """A sweep drawing ``keys`` can run summaries-only: the draws leave the model as it is.

    The initial state and T only (no default draws, which vary the robot), at a control
    period of one timestep: the episodes share the scenario's compiled robot.
    """
    return (scenario.steps_per_control == 1 and not defaults
            and all(k.startswith("initial.") or k == "controller.T" for k in keys))


class Summaries:
    """The checks' Summary of every episode, accumulated step by step (no trajectory kept).

    The summaries-only mode of sim.batched (``summaries``) calls ``step`` after each
    batched step; ``result()`` gives what Experiment.summarize gives from a recorded run.

    Fast path: with ``compiled`` (the default) a step is one numba kernel
    (``_summary_step``, the same updates episode by episode); ``numpy_step`` is the
    numpy form, its reference (tests: the two agree to 1e-12).

    Args:
        experiments: one sim.exercises.ex2.exercise.Experiment per episode.
        batch: the persistent mujoco.batch.Batch they run in.
        model: the batch's model.
        compiled: run the kernel (False: the numpy form).
    """

    def __init__(self, experiments: Sequence[Any], batch: Batch, model: mujoco.MjModel, *,
                 compiled: bool = True):
        nsim, nv = len(experiments), model.nv
        self._qpos, self._qvel, self._qacc = batch.bind("qpos"), batch.bind("qvel"), batch.bind("qacc")
        self.q0 = np.array([e.q0 for e in experiments])  # (nsim, nv)
        self.qdot0 = np.array([e.qdot0 for e in experiments])  # (nsim, nv)
        self.i_T = np.array([e.i_T for e in experiments])  # (nsim,)
        limits = [e.A_max for e in experiments]
        if any(a is None for a in limits) and not all(a is None for a in limits):
            raise ValueError("episodes with and without A_max cannot share a batch's summaries")
        # (nsim, nv) 1 / A_max_i [s^2/rad], None without A_max
        self._inv_A = None if limits[0] is None else 1.0 / np.array(limits, float)
        self._first_rest = int(self.i_T.min())
        self.q_T = np.zeros((nsim, nv))
        self.qdot_T = np.zeros((nsim, nv))
        self.qacc_0 = np.zeros((nsim, nv))
        self.drift = np.zeros(nsim)
        self.peak = np.full(nsim, -np.inf)
        self.peak_joint = np.full(nsim, -1)
        # Coordination: distance of q - q0 from the line along qdot0; tau's jumps and peak.
        self._u = self.qdot0 / np.linalg.norm(self.qdot0, axis=1, keepdims=True)  # (nsim, nv)
        self.coord = np.zeros(nsim)
        self.jump = np.zeros(nsim)
        self.tau_peak = np.zeros(nsim)
        self._tau_prev = np.zeros((nsim, nv))
        self._dq = np.zeros((nsim, nv))
        self._dev = np.zeros(nsim)
        self._tmp = np.zeros(nsim)
        self._arange = np.arange(nsim)
        self.compiled = bool(compiled)
        # The kernel's form of the bounds: no A_max is an empty (nsim, 0) array.
        self._inv_A_k = np.zeros((nsim, 0)) if self._inv_A is None else self._inv_A
        self._i_T = self.i_T.astype(np.int64)

    def step(self, j: int, tau: np.ndarray) -> None:
        """After step ``j``: qpos/qvel hold state row j + 1, qacc the step's, tau its command."""
        if not self.compiled:
            self.numpy_step(j, tau)
            return
        _summary_step(j, tau, self._qpos, self._qvel, self._qacc, self.q0, self._u,
                      self._inv_A_k, self._i_T, self.tau_peak, self.jump, self._tau_prev,
                      self.coord, self.qacc_0, self.peak, self.peak_joint, self.q_T,
                      self.qdot_T, self.drift)

    def numpy_step(self, j: int, tau: np.ndarray) -> None:
        """The step's numpy form, the kernel's reference."""
        qpos, qvel, qacc, dq, tmp = self._qpos, self._qvel, self._qacc, self._dq, self._tmp
        np.maximum(self.tau_peak, np.abs(tau).max(axis=1), out=self.tau_peak)
        if j:
            np.subtract(tau, self._tau_prev, out=dq)
            np.maximum(self.jump, np.abs(dq).max(axis=1), out=self.jump)
        self._tau_prev[:] = tau
        np.subtract(qpos, self.q0, out=dq)
        np.einsum("ij,ij->i", dq, self._u, out=tmp)
        dq -= tmp[:, None] * self._u
        np.maximum(self.coord, np.sqrt(np.einsum("ij,ij->i", dq, dq)), out=self.coord)
        if j == 0:
            self.qacc_0[:] = qacc
        if self._inv_A is not None:
            ratio = np.abs(qacc) * self._inv_A  # (nsim, nv)
            joint = ratio.argmax(axis=1)
            r = ratio[self._arange, joint]
            better = r > self.peak
            self.peak[better] = r[better]
            self.peak_joint[better] = joint[better]
        row = j + 1
        if row >= self._first_rest:
            arrive = self.i_T == row
            if arrive.any():
                self.q_T[arrive] = qpos[arrive]
                self.qdot_T[arrive] = qvel[arrive]
            np.abs(qpos - self.q_T, out=dq).max(axis=1, out=self._dev)
            self._dev[self.i_T > row] = 0.0
            np.maximum(self.drift, self._dev, out=self.drift)

    def result(self) -> list[Summary]:
        """One Summary per episode."""
        with_A = self._inv_A is not None
        return [Summary(q_T=self.q_T[e].copy(), qdot_T=self.qdot_T[e].copy(),
                        qdot_start=self.qdot0[e].copy(), qacc_0=self.qacc_0[e].copy(),
                        drift=float(self.drift[e]),
                        peak_ratio=float(self.peak[e]) if with_A else float("nan"),
                        peak_joint=int(self.peak_joint[e]), coordination=float(self.coord[e]),
                        tau_jump=float(self.jump[e]), tau_peak=float(self.tau_peak[e]))
                for e in range(len(self.drift))]


@jit
def _max(a: float, b: float) -> float:
    """max(a, b) that returns NaN if either is NaN, as np.maximum and ndarray.max."""
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@jit
def _summary_step(j: int, tau: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
                  qacc: np.ndarray, q0: np.ndarray, u: np.ndarray, inv_A: np.ndarray,
                  i_T: np.ndarray, tau_peak: np.ndarray, jump: np.ndarray,
                  tau_prev: np.ndarray, coord: np.ndarray, qacc_0: np.ndarray,
                  peak: np.ndarray, peak_joint: np.ndarray, q_T: np.ndarray,
                  qdot_T: np.ndarray, drift: np.ndarray) -> None:
    """Summaries.numpy_step episode by episode (inv_A (nsim, 0): no A_max)."""
    nsim, nv = tau.shape
    row = j + 1
    for e in range(nsim):
        m = abs(tau[e, 0])
        for i in range(1, nv):
            m = _max(m, abs(tau[e, i]))
        tau_peak[e] = _max(tau_peak[e], m)
        if j:
            m = abs(tau[e, 0] - tau_prev[e, 0])
            for i in range(1, nv):
                m = _max(m, abs(tau[e, i] - tau_prev[e, i]))
            jump[e] = _max(jump[e], m)
        for i in range(nv):
            tau_prev[e, i] = tau[e, i]
        # Coordination: the distance of q - q0 from the line along qdot0 (u, unit).
        along = 0.0
        for i in range(nv):
            along += (qpos[e, i] - q0[e, i]) * u[e, i]
        off2 = 0.0
        for i in range(nv):
            d = (qpos[e, i] - q0[e, i]) - along * u[e, i]
            off2 += d * d
        coord[e] = _max(coord[e], math.sqrt(off2))
        if j == 0:
            for i in range(nv):
                qacc_0[e, i] = qacc[e, i]
        if inv_A.shape[1]:
            # The joint of the largest |qacc| / A_max (the first of equals, or of NaNs).
            joint = 0
            r = abs(qacc[e, 0]) * inv_A[e, 0]
            if r == r:
                for i in range(1, nv):
                    ri = abs(qacc[e, i]) * inv_A[e, i]
                    if ri != ri:
                        joint, r = i, ri
                        break
                    if ri > r:
                        joint, r = i, ri
            if r > peak[e]:
                peak[e] = r
                peak_joint[e] = joint
        if i_T[e] == row:
            for i in range(nv):
                q_T[e, i] = qpos[e, i]
                qdot_T[e, i] = qvel[e, i]
        if i_T[e] <= row:  # at rest from row i_T on: how far q has moved since
            m = abs(qpos[e, 0] - q_T[e, 0])
            for i in range(1, nv):
                m = _max(m, abs(qpos[e, i] - q_T[e, i]))
            drift[e] = _max(drift[e], m)
