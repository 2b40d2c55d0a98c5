"""Exercise 2's batched path: every episode at once on ``mujoco.batch``, the law vectorized.

The fast path steps every episode at once with ``mujoco.batch.Batch`` (a persistent
batch: one MjData per episode, stepped on a thread pool) and evaluates the control law
across episodes as (nsim, nv) arrays (controllers.stop_to_rest.BatchedStopToRest). Each
batched step is mj_step followed by the velocity stage at the new state, so the law
sees what the one-at-a-time loop's controller sees after mj_step1. That loop
(sim.runner / sim.loop) stays the reference: tests check the same trajectories to 1e-9.
The checks are the exercise's own (sim.exercises.ex2.exercise.Experiment.checks_from), fed with
per-episode summaries accumulated during the run, so no trajectory is stored.

It applies when every episode shares the model, the duration and A_max: the drawn keys
are the initial state and T only (``applies``), with the exam's law, at a control
period of one timestep.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from controllers.stop_to_rest import BatchedStopToRest
from sim.errors import ScenarioError, SimulationError
from sim.exercises.ex2.exercise import Experiment, Summary
from sim.model import Robot
from sim.scenario import Initial, Scenario

Progress = Callable[[int, int], None]  # (steps done, steps in all)

# Batched steps between two reads of the warning counters and the state's finiteness.
_CHECK_EVERY = 200


@dataclass
class BatchRun:
    """A batched run: per-episode summaries, and the trajectories when recorded.

    Attributes:
        summaries: one ex2 Summary per episode.
        q: (N, steps + 1, n) positions, only with record=True (else None).
        qdot: (N, steps + 1, n) velocities, with record=True.
        qacc: (N, steps, n) accelerations of each step, with record=True.
        ctrl: (N, steps, n) commands of each step, with record=True.
    """

    summaries: list[Summary]
    q: np.ndarray | None = None
    qdot: np.ndarray | None = None
    qacc: np.ndarray | None = None
    ctrl: np.ndarray | None = None


def episode_scenario(scenario: Scenario, q0: np.ndarray, qdot0: np.ndarray) -> Scenario:
    """The scenario with its initial state replaced (same everything else)."""
    initial = Initial(q=tuple(float(v) for v in q0), qdot=tuple(float(v) for v in qdot0))
    return scenario.model_copy(update={"initial": initial})


def applies(scenario: Scenario, keys: tuple[str, ...], *, defaults: bool, law: Any) -> bool:
    """The batched path can run this sweep (see the module's docstring)."""
    return (scenario.controller.type == "stop_to_rest" and law is None
            and scenario.controller.law is None and scenario.steps_per_control == 1
            and not defaults and not scenario.answers
            and all(k.startswith("initial.") or k == "controller.T" for k in keys))


def draw_episodes(
    scenario: Scenario, robot: Robot, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray, list[Experiment], int]:
    """N random initial states of the sweep section, and their validated experiments.

    Episode i is drawn as every backend draws it (sim.sweep.episodes, seed (seed, i)).

    Returns:
        (q0 (N, n), qdot0 (N, n), experiments, number of rejected draws).

    Raises:
        ScenarioError: a bad section, or an episode with no feasible draw.
    """
    from sim import distributions
    from sim.sweep import episodes

    plan = distributions.plan(scenario, legacy_entries(scenario, robot))
    spec = episodes.make_spec(scenario, plan, seed=seed, law=None)
    exps: list[Experiment] = []
    rejected = 0
    for i in range(n):
        got = episodes.draw_feasible(spec, i, lambda sc: Experiment(sc, robot))
        if isinstance(got, episodes.Row):
            raise ScenarioError(got.reason or "no feasible draw", source=scenario.source,
                                key="sweep")
        exps.append(got[1])
        rejected += got[2]
    return (np.array([e.q0 for e in exps]), np.array([e.qdot0 for e in exps]), exps, rejected)


def legacy_entries(scenario: Scenario, robot: Robot) -> dict[str, Any]:
    """``sweep.qdot_max`` as distributions of the initial state.

    q0_i uniform in joint i's range ([-pi, pi] for an unlimited hinge), qdot0_i uniform
    in [-qdot_max_i, qdot_max_i].

    Raises:
        ScenarioError: a qdot_max of the wrong length.
    """
    from sim.distributions import Uniform

    if scenario.sweep is None or scenario.sweep.qdot_max is None:
        return {}
    vmax = scenario.sweep.qdot_max
    if len(vmax) != robot.n:
        raise ScenarioError(f"expected {robot.n} numbers, got {len(vmax)}",
                            source=scenario.source, key="sweep.qdot_max")
    out: dict[str, Any] = {}
    for i in range(robot.n):
        lo, hi = robot.joint_range(i) or (-math.pi, math.pi)
        out[f"initial.q.{i}"] = Uniform(float(lo), float(hi))
    for i, v in enumerate(vmax):
        out[f"initial.qdot.{i}"] = Uniform(-float(v), float(v))
    return out


def run_batched(
    robot: Robot,
    experiments: list[Experiment],
    *,
    nthread: int = 0,
    record: bool = False,
    progress: Progress | None = None,
) -> BatchRun:
    """Step every episode at once and summarize each for the exercise's checks.

    Args:
        robot: the compiled robot (the scenario's timestep and integrator).
        experiments: one ex2 Experiment per episode (initial state, T, A_max).
        nthread: threads of the batch (0: all CPUs).
        record: keep the full trajectories (memory N x steps; for tests).
        progress: called as progress(steps_done, steps_total) now and then.

    Raises:
        SimulationError: a MuJoCo warning or a non-finite state in some episode.
    """
    m = robot.model
    nsim, nv = len(experiments), m.nv
    h = m.opt.timestep
    n_steps = int(round(experiments[0].duration / h))
    q0 = np.array([e.q0 for e in experiments])  # (nsim, nv)
    qdot0 = np.array([e.qdot0 for e in experiments])  # (nsim, nv)
    T = np.array([e.T for e in experiments])  # (nsim,) [s]
    i_T = np.array([e.i_T for e in experiments])  # (nsim,)
    A_max = experiments[0].A_max
    law = BatchedStopToRest(m, qdot0, T,
                            formulas="printed" if experiments[0].printed else "corrected")

    b = mjbatch.Batch(m, nsim=nsim, nthread=nthread, persistent=True)
    qpos, qvel, ctrl, t_sim = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("time")
    b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    qpos[:] = q0
    qvel[:] = qdot0
    b.forward()  # as Simulation.reset: mj_forward at t = 0
    M, bias, qacc = b.bind("M"), b.bind("qfrc_bias"), b.bind("qacc")
    vel_stage = mujoco.mjtStage.mjSTAGE_VEL.value

    rec: dict[str, np.ndarray] = {}
    if record:
        rec = {"q": np.empty((nsim, n_steps + 1, nv)), "qdot": np.empty((nsim, n_steps + 1, nv)),
               "qacc": np.empty((nsim, n_steps, nv)), "ctrl": np.empty((nsim, n_steps, nv))}
    q_T = np.zeros((nsim, nv))
    qdot_T = np.zeros((nsim, nv))
    qacc_0 = np.zeros((nsim, nv))
    drift = np.zeros(nsim)
    peak = np.full(nsim, -np.inf)
    peak_joint = np.full(nsim, -1)
    inv_A = None if A_max is None else 1.0 / A_max
    first_rest = int(i_T.min())
    dev = np.zeros(nsim)
    tau = np.zeros((nsim, nv))
    arange = np.arange(nsim)
    # Coordination: distance of q - q0 from the line along qdot0; tau's jumps and peak.
    u = qdot0 / np.linalg.norm(qdot0, axis=1, keepdims=True)  # (nsim, nv)
    coord = np.zeros(nsim)
    jump = np.zeros(nsim)
    tau_peak = np.zeros(nsim)
    tau_prev = np.zeros((nsim, nv))
    dq = np.zeros((nsim, nv))
    tmp = np.zeros(nsim)

    for j in range(n_steps):
        if record:
            rec["q"][:, j] = qpos
            rec["qdot"][:, j] = qvel
        law(t_sim, M, bias, tau)
        ctrl[:] = tau
        np.maximum(tau_peak, np.abs(tau).max(axis=1), out=tau_peak)
        if j:
            np.subtract(tau, tau_prev, out=dq)
            np.maximum(jump, np.abs(dq).max(axis=1), out=jump)
        tau_prev[:] = tau
        b.step(stage=vel_stage)
        np.subtract(qpos, q0, out=dq)
        np.einsum("ij,ij->i", dq, u, out=tmp)
        dq -= tmp[:, None] * u
        np.maximum(coord, np.sqrt(np.einsum("ij,ij->i", dq, dq)), out=coord)
        # State row j + 1 is now in qpos/qvel; qacc is the acceleration of step j.
        if record:
            rec["qacc"][:, j] = qacc
            rec["ctrl"][:, j] = tau
        if j == 0:
            qacc_0[:] = qacc
        if inv_A is not None:
            ratio = np.abs(qacc) * inv_A  # (nsim, nv)
            joint = ratio.argmax(axis=1)
            r = ratio[arange, joint]
            better = r > peak
            peak[better] = r[better]
            peak_joint[better] = joint[better]
        row = j + 1
        if row >= first_rest:
            arrive = i_T == row
            if arrive.any():
                q_T[arrive] = qpos[arrive]
                qdot_T[arrive] = qvel[arrive]
            np.abs(qpos - q_T, out=tau).max(axis=1, out=dev)
            dev[i_T > row] = 0.0
            np.maximum(drift, dev, out=drift)
        if row % _CHECK_EVERY == 0 or row == n_steps:
            _check_batch(b, qpos, qvel, step=row, h=h)
            if progress is not None:
                progress(row, n_steps)
    if record:
        rec["q"][:, n_steps] = qpos
        rec["qdot"][:, n_steps] = qvel
    summaries = [
        Summary(q_T=q_T[e].copy(), qdot_T=qdot_T[e].copy(), qdot_start=qdot0[e].copy(),
                qacc_0=qacc_0[e].copy(), drift=float(drift[e]),
                peak_ratio=float(peak[e]) if inv_A is not None else float("nan"),
                peak_joint=int(peak_joint[e]), coordination=float(coord[e]),
                tau_jump=float(jump[e]), tau_peak=float(tau_peak[e]))
        for e in range(nsim)
    ]
    return BatchRun(summaries=summaries, q=rec.get("q"), qdot=rec.get("qdot"),
                    qacc=rec.get("qacc"), ctrl=rec.get("ctrl"))


def _check_batch(b: Any, qpos: np.ndarray, qvel: np.ndarray, *, step: int, h: float) -> None:
    """Raise SimulationError naming the first episode with a warning or a non-finite state."""
    # (nsim, nwarn, 2): mjWarningStat's lastinfo, then number (the counter).
    warned = b.warning[:, :, 1].any(axis=1)  # (nsim,) any warning counter set
    bad = warned | ~np.isfinite(qpos).all(axis=1) | ~np.isfinite(qvel).all(axis=1)
    if bad.any():
        e = int(np.argmax(bad))
        names = [mujoco.mjtWarning(i).name.removeprefix("mjWARN_")
                 for i in range(b.warning.shape[1]) if b.warning[e, i, 1]]
        raise SimulationError(f"episode {e}: {'warning' if names else 'non-finite state'} "
                              f"within the last {_CHECK_EVERY} steps", step=step, time=step * h,
                              warning=", ".join(names) or None)
