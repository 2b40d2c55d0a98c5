"""``testbed sweep``: one scenario from many random initial states, worst error per check.

The initial states are drawn with a seeded generator: q uniform in the joint ranges
([-pi, pi] where a joint has none), qdot0_i uniform in [-qdot_max_i, qdot_max_i]
(``sweep.qdot_max`` of the scenario). A draw whose planned motion would leave a joint
range (joint limits would add constraint forces) is drawn again.

The fast path steps every episode at once with ``mujoco.batch.Batch`` (a persistent
batch: one MjData per episode, stepped on a thread pool) and evaluates the control law
across episodes as (nsim, nv) arrays (controllers.stop_to_rest.BatchedStopToRest). Each
batched step is mj_step followed by the velocity stage at the new state, so the law
sees what the one-at-a-time loop's controller sees after mj_step1. That loop
(sim.runner / sim.loop) stays the reference: tests check the same trajectories to 1e-9.
The checks are the exercise's own (sim.exercises.ex2.Experiment.checks_from), fed with
per-episode summaries accumulated during the run, so no trajectory is stored.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from controllers.stop_to_rest import BatchedStopToRest
from sim.checks import Check
from sim.errors import ScenarioError, SimulationError
from sim.exercises.ex2 import Experiment, Summary
from sim.model import Robot
from sim.runner import build_robot
from sim.scenario import Initial, Scenario, load

Progress = Callable[[int, int], None]

# Batched steps between two reads of the warning counters and the state's finiteness.
_CHECK_EVERY = 200
# Draws per episode before giving up on finding an initial state inside the ranges.
_MAX_DRAWS = 100


@dataclass(frozen=True)
class Worst:
    """The worst episode of one check over the sweep.

    Attributes:
        name: the check's name.
        error: its largest error over the episodes.
        tol: its tolerance.
        episode: the episode with that error.
        n_failed: episodes where the check failed.
        passed: no episode failed it.
    """

    name: str
    error: float
    tol: float
    episode: int
    n_failed: int
    passed: bool

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "error": self.error if math.isfinite(self.error) else None,
                "tol": self.tol, "episode": self.episode, "n_failed": self.n_failed,
                "passed": self.passed}


@dataclass
class SweepResult:
    """What a sweep produced.

    Attributes:
        scenario: the swept scenario.
        seed: seed of the initial-state generator.
        q0: (N, n) initial configurations.
        qdot0: (N, n) initial velocities.
        worst: one Worst per check, in the exercise's order.
        wall_time: seconds spent stepping and checking (not drawing) [s].
        redraws: draws rejected because the motion would leave a joint range.
    """

    scenario: Scenario
    seed: int
    q0: np.ndarray
    qdot0: np.ndarray
    worst: list[Worst]
    wall_time: float
    redraws: int = 0

    @property
    def n(self) -> int:
        """Number of episodes."""
        return len(self.q0)

    @property
    def passed(self) -> bool:
        """Every check passed in every episode."""
        return all(w.passed for w in self.worst)

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``testbed sweep --json``."""
        return {"scenario": self.scenario.name, "episodes": self.n, "seed": self.seed,
                "passed": self.passed, "wall_time": self.wall_time, "redraws": self.redraws,
                "checks": [w.as_dict() for w in self.worst]}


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


def _check_sweepable(scenario: Scenario) -> None:
    src = scenario.source
    if scenario.controller.type != "stop_to_rest":
        raise ScenarioError(f"expected controller type stop_to_rest for a sweep, got "
                            f"{scenario.controller.type!r}", source=src, key="controller.type")
    if scenario.steps_per_control != 1:
        raise ScenarioError("expected the control period to be the timestep for a sweep, got "
                            f"{scenario.control_period:g} s", source=src, key="control_period")
    if scenario.sweep is None:
        raise ScenarioError("expected a sweep section with qdot_max (the |qdot0_i| bounds), "
                            "got none", source=src, key="sweep")


def draw_episodes(
    scenario: Scenario, robot: Robot, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray, list[Experiment], int]:
    """N random initial states and their validated experiments.

    Returns:
        (q0 (N, n), qdot0 (N, n), experiments, number of rejected draws).

    Raises:
        ScenarioError: no sweep section, a qdot_max of the wrong length, or no valid draw.
    """
    _check_sweepable(scenario)
    assert scenario.sweep is not None
    nj = robot.n
    vmax = np.array(scenario.sweep.qdot_max, dtype=float)
    if vmax.shape != (nj,):
        raise ScenarioError(f"expected {nj} numbers, got {len(vmax)}", source=scenario.source,
                            key="sweep.qdot_max")
    lo = np.empty(nj)
    hi = np.empty(nj)
    for i in range(nj):
        rng_i = robot.joint_range(i)
        lo[i], hi[i] = rng_i if rng_i is not None else (-math.pi, math.pi)
    rng = np.random.default_rng(seed)
    q0 = np.empty((n, nj))
    qdot0 = np.empty((n, nj))
    experiments: list[Experiment] = []
    rejected = 0
    for e in range(n):
        for _ in range(_MAX_DRAWS):
            q = rng.uniform(lo, hi)
            v = rng.uniform(-vmax, vmax)
            try:
                exp = Experiment(episode_scenario(scenario, q, v), robot)
            except ScenarioError:
                rejected += 1
                continue
            break
        else:
            raise ScenarioError(f"found no initial state whose motion stays in the joint ranges "
                                f"in {_MAX_DRAWS} draws", source=scenario.source, key="sweep")
        q0[e], qdot0[e] = q, v
        experiments.append(exp)
    return q0, qdot0, experiments, rejected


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


def worst_of(checks: list[list[Check]]) -> list[Worst]:
    """The worst error of each check over the episodes (checks[episode][i])."""
    out = []
    for i, first in enumerate(checks[0]):
        errors = np.array([ep[i].error for ep in checks])
        failed = [not ep[i].passed for ep in checks]
        e = int(np.argmax(np.nan_to_num(errors, nan=np.inf)))
        out.append(Worst(name=first.name, error=float(errors[e]), tol=first.tol, episode=e,
                         n_failed=int(sum(failed)), passed=not any(failed)))
    return out


def sweep(
    scenario: Scenario | str,
    *,
    n: int,
    seed: int = 0,
    nthread: int = 0,
    progress: Progress | None = None,
) -> SweepResult:
    """Run ``scenario`` from ``n`` random initial states; the worst error of each check.

    Raises:
        ScenarioError: bad input (checked before any stepping).
        SimulationError: the physics failed in some episode.
    """
    if not isinstance(scenario, Scenario):
        scenario = load(scenario)
    if n < 1:
        raise ScenarioError(f"expected at least 1 episode, got {n}", source=scenario.source)
    _check_sweepable(scenario)
    robot = build_robot(scenario)  # the one-run path's build, with its error naming
    q0, qdot0, experiments, rejected = draw_episodes(scenario, robot, n, seed)
    start = time.perf_counter()
    run = run_batched(robot, experiments, nthread=nthread, progress=progress)
    checks = [exp.checks_from(s) for exp, s in zip(experiments, run.summaries, strict=True)]
    wall = time.perf_counter() - start
    return SweepResult(scenario=scenario, seed=seed, q0=q0, qdot0=qdot0, worst=worst_of(checks),
                       wall_time=wall, redraws=rejected)


def terminal_progress(stream: IO[str] | None = None) -> Progress | None:
    """A progress bar on ``stream`` (default stderr) if it is a terminal, else None."""
    out = stream if stream is not None else sys.stderr
    if not out.isatty():
        return None
    start = time.perf_counter()

    def show(done: int, total: int) -> None:
        frac = done / total
        width = 30
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        elapsed = time.perf_counter() - start
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        out.write(f"\r[{bar}] {100 * frac:5.1f}%  {elapsed:6.1f} s, ~{eta:5.1f} s left")
        if done >= total:
            out.write("\n")
        out.flush()

    return show


def format_table(result: SweepResult) -> str:
    """The worst error of each check as an aligned text table."""
    rows = [("check", "worst error", "tol", "episode", "failed", "pass")]
    for w in result.worst:
        rows.append((w.name, f"{w.error:.3g}", f"{w.tol:.3g}", str(w.episode),
                     f"{w.n_failed}/{result.n}", "yes" if w.passed else "NO"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(wd) for c, wd in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * wd for wd in widths))
    verdict = "passed" if result.passed else "FAILED"
    head = (f"{result.scenario.name}: sweep of {result.n} episodes (seed {result.seed}) "
            f"{verdict} in {result.wall_time:.1f} s")
    return "\n".join([head, *lines])
