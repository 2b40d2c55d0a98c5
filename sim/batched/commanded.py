"""Episodes of one mujoco.batch whose commands come from outside: a judge's law process.

sim.batched steps the exam's law across episodes. Here the law is not the judge's: each
control step, ``source`` (a ``CommandSource``, e.g. sim.grading.batched_judge's exchange
with a law process) gives the command of every running episode, (nsim, nu) in one
array, and the judge's actuation applies it as sim.actuation.Torque does (the command
is the actuators' ctrl). Recording (the loop's Trajectory: state before each step,
command, ctrl, qacc, the exercise's signals) and the stepping (mj_step, then the
velocity stage at the new state, as sim.batched) are sim.batched's.

Each episode fails alone, as sim.loop.Simulation.steps fails its one run, at the same
step and with the same error:

- its law raised, or answered a command of the wrong length: a sim.law.LawError at
  that control step, unless MuJoCo had already flagged its state in the chunk of
  CHECK_EVERY steps (then the divergence is the failure, as the loop reports it);
- a non-finite command: a LawError at the first such step, found when its chunk is
  checked (the episode is stepped on to the chunk's end, as the loop steps it);
- a MuJoCo warning or a non-finite state (the divergence): a SimulationError at the first
  step with an insane acceleration or control in the chunk, naming the joint and the
  warning.

A failed episode stops stepping (``Batch.step(ids=...)`` steps the others) and is not
asked for commands again. ``run`` returns, per episode, its Trajectory or its error.

``takes_commands(scenario)``: the scenario's exercise has a batched form whose
``Episodes`` takes a command source (``Episodes(experiments, batch, model,
commands=...)``; its module's ``COMMANDS`` is True) and that form takes the scenario.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np

from sim import memory_budget
from sim.actuation import Torque
from sim.batched import _VEL, _layout, _module, _schedule, _started, columns
from sim.errors import SimulationError
from sim.law import LawError
from sim.law_failures import non_finite
from sim.loop import CHECK_EVERY, Trajectory, diverged_joint, insane, row_widths, warning_names
from sim.scenario import Scenario

if TYPE_CHECKING:
    from mujoco.batch import Batch


class CommandSource(Protocol):
    """Where the commands of a commanded batch come from (a law process, in grading).

    A round is ``post`` (the request, at the running episodes' state) then ``collect``
    (its answer). Between the two, ``run_together`` steps the other batches, so that the
    source works on this batch's request meanwhile.
    """

    def post(self, batch: Batch, running: np.ndarray, reset: bool) -> None:
        """Ask for the commands of episodes ``running`` at their state.

        ``reset``: ask for their laws' reset at t = 0 instead.
        """

    def collect(self) -> tuple[np.ndarray, dict[int, LawError]]:
        """The answer of the request posted last.

        Returns:
            (nsim, nu) commands (the rows of other episodes and of failed ones: anything,
            not applied), and the failures by episode.
        """


def takes_commands(scenario: Scenario) -> bool:
    """The scenario's exercise has a batched form that takes commands from outside."""
    module = _module(scenario.controller.type)
    return (module is not None and bool(getattr(module, "COMMANDS", False))
            and bool(module.supports(scenario)))


def groups(experiments: Sequence[Any]) -> list[list[int]]:
    """The indices of the experiments that can share a commanded batch, group by group.

    The law is outside: only the exercise, the model's layout and the timing matter.
    """
    out: dict[tuple[Any, ...], list[int]] = {}
    for i, exp in enumerate(experiments):
        sc = exp.scenario
        key = (sc.controller.type, _layout(exp.robot.model), sc.timestep, sc.integrator,
               sc.steps_per_control)
        out.setdefault(key, []).append(i)
    return list(out.values())


def run(experiments: Sequence[Any], source: CommandSource, *, nthread: int = 1
        ) -> list[Trajectory | SimulationError]:
    """Step the experiments on one batch with the commands of ``source``; each one's end.

    Args:
        experiments: built Experiments (sim.exercises) of one group (``groups``), their
            controllers sim.actuation.Torque, their exercise's batched form taking
            commands (``takes_commands``).
        source: the commands of each control step.
        nthread: threads of the batch.

    Returns:
        Per experiment, its Trajectory (it went to its end) or the SimulationError it
        failed with (a LawError when the law failed), placed at its step as the loop
        places it.
    """
    return run_together([(experiments, source)], nthread=nthread)[0]


def run_together(parts: Sequence[tuple[Sequence[Any], CommandSource]], *, nthread: int = 1
                 ) -> list[list[Trajectory | SimulationError]]:
    """``run`` of each part on a batch of its own, the parts' rounds interleaved.

    Each part posts its control step's request, then the next part is stepped to its own
    request, and so on round the parts: while the judge steps one part's batch, the
    source (a law process on another core) answers the other's request. Each part's
    results are ``run``'s: the interleaving changes no step of any batch.
    """
    runs = [_stepped(list(exps), source, nthread=nthread) for exps, source in parts]
    out: list[list[Trajectory | SimulationError] | None] = [None] * len(runs)
    live = list(range(len(runs)))
    while live:
        for i in list(live):
            try:
                next(runs[i])
            except StopIteration as stop:
                out[i] = stop.value
                live.remove(i)
    return [r for r in out if r is not None]


def _stepped(experiments: list[Any], source: CommandSource, *, nthread: int
             ) -> Generator[None, None, list[Trajectory | SimulationError]]:
    """``run``, as a generator that yields between each request and its answer."""
    first = experiments[0]
    sc = first.scenario
    for e in experiments:
        if not isinstance(e.controller, Torque):
            raise ValueError(f"expected a torque law (sim.actuation.Torque), got "
                             f"{type(e.controller).__name__}")
    models, ends = _schedule(experiments)
    m = models[0]
    nsim = len(experiments)
    h = float(m.opt.timestep)
    n_steps = int(ends.max())
    spc = sc.steps_per_control
    widths = row_widths(m, first.probes, first.controller)
    memory_budget.check_fits(sc, n_steps, [w * nsim for w in widths.values()])

    b, (qpos, qvel, ctrl, qacc) = _started(m, models, experiments, nthread)
    failed: dict[int, SimulationError] = {}
    # What each control step asks: the episodes still stepping, and their failures.
    running = np.arange(nsim)
    law_failed: dict[int, LawError] = {}

    def commands() -> np.ndarray:  # the answer of the request posted before control()
        got, failures = source.collect()
        law_failed.update(failures)
        return got

    episodes = _module(sc.controller.type).Episodes(experiments, b, m, commands=commands)
    names = [p.name for p in first.probes]
    if [s.name for s in episodes.signals] != names:
        raise AssertionError(f"batched signals {[s.name for s in episodes.signals]} are not the "
                             f"loop's probes {names}")
    source.post(b, running, True)  # the loop's reset: step 0, t = 0
    yield
    for e, exc in source.collect()[1].items():
        failed[e] = exc
    nq, nv, nu = m.nq, m.nv, m.nu
    # Mapped before the loop, not page by page inside it (sim.batched.columns).
    U = columns.empty((nsim, n_steps, nu))
    A = columns.empty((nsim, n_steps, nv))
    C = columns.empty((nsim, n_steps, nu))
    Q = columns.empty((nsim, n_steps + 1, nq))
    V = columns.empty((nsim, n_steps + 1, nv))
    S = {s.name: columns.empty((nsim, n_steps, *s.shape)) for s in episodes.signals}
    before = [(s.read, S[s.name], (nsim, *s.shape)) for s in episodes.signals if not s.after]
    after = [(s.read, S[s.name], (nsim, *s.shape)) for s in episodes.signals if s.after]
    active = ends > 0
    for e in failed:
        active[e] = False
    ids: np.ndarray | None = None if active.all() else np.flatnonzero(active)
    running = np.flatnonzero(active)
    start = 0  # the chunk's first step
    command = np.zeros((nsim, nu))
    end_steps = set(ends.tolist())
    # A diverging episode's law may overflow: its chunk check names it. The state is set
    # once for the loop: entering np.errstate costs microseconds at every step.
    with np.errstate(all="ignore"):
        for j in range(n_steps):
            if not running.size:
                break
            Q[:, j] = qpos
            V[:, j] = qvel
            if j % spc == 0:
                law_failed.clear()
                source.post(b, running, False)
                yield  # the other parts step meanwhile
                command = episodes.control()  # writes ctrl, with the answer
                if law_failed:  # they stop here: the loop's failure at step j
                    for e, exc in law_failed.items():
                        failed[e] = _law_failure(b, e, exc, C, A, U, start, j, h, experiments[e])
                        active[e] = False
                    running = np.flatnonzero(active)
                    ids = running
                    if not running.size:
                        break
            C[:, j] = command
            for read, out, shape in before:
                out[:, j] = read().reshape(shape)
            b.step(ids=ids, stage=_VEL)
            U[:, j] = ctrl
            A[:, j] = qacc
            for read, out, shape in after:
                out[:, j] = read().reshape(shape)
            if (j + 1) % CHECK_EVERY == 0 or j + 1 in end_steps:
                last = ends == j + 1
                due = np.flatnonzero(active & (last | ((j + 1) % CHECK_EVERY == 0)))
                for e in due.tolist():
                    chunk = _chunk_failure(b, e, C, A, U, start, j + 1, h, experiments[e])
                    if chunk is not None:
                        failed[e] = chunk
                        active[e] = False
                    elif last[e]:
                        Q[e, j + 1] = qpos[e]
                        V[e, j + 1] = qvel[e]
                        active[e] = False
                if (j + 1) % CHECK_EVERY == 0:
                    start = j + 1
                running = np.flatnonzero(active)
                ids = None if running.size == nsim else running
    t = h * np.arange(n_steps + 1)  # each episode starts at t = 0 (Simulation.reset)
    results: list[Trajectory | SimulationError] = []
    for e in range(nsim):
        if e in failed:
            results.append(failed[e])
            continue
        n = int(ends[e])
        results.append(Trajectory(timestep=h, t=t[:n + 1].copy(), q=Q[e, :n + 1],
                              qdot=V[e, :n + 1], ctrl=U[e, :n], qacc=A[e, :n],
                              command=C[e, :n], signals={k: v[e, :n] for k, v in S.items()}))
    return results


def _law_failure(b: Batch, e: int, exc: LawError, C: np.ndarray, A: np.ndarray, U: np.ndarray,
                 start: int, j: int, h: float, experiment: Any) -> SimulationError:
    """The failure of episode ``e`` whose law failed at step ``j`` (sim.loop's order).

    The commands and the state of the chunk's steps before ``j`` are checked first: a
    non-finite command there, or a state MuJoCo had flagged, is the failure.
    """
    law = experiment.controller.law
    earlier = _command_failure(e, law, C, A, start, j, h)
    if earlier is not None:
        return earlier
    diverged = _divergence(b, e, A, U, start, j, h, experiment, failed_at=j)
    if diverged is not None:
        return diverged
    return exc.at(j, j * h)


def _chunk_failure(b: Batch, e: int, C: np.ndarray, A: np.ndarray, U: np.ndarray, start: int,
                   end: int, h: float, experiment: Any) -> SimulationError | None:
    """The failure of episode ``e`` in steps [start, end), or None (its chunk is sane)."""
    law = experiment.controller.law
    exc = _command_failure(e, law, C, A, start, end, h)
    if exc is not None:
        return exc
    return _divergence(b, e, A, U, start, end, h, experiment)


def _command_failure(e: int, law: Any, C: np.ndarray, A: np.ndarray, start: int, end: int,
                     h: float) -> LawError | None:
    """sim.loop's _check_commands: the first non-finite command of the chunk, if the law's.

    None when every command is finite, or when an earlier step's acceleration was
    already insane (the state diverged first: the divergence is the failure).
    """
    rows = C[e, start:end]
    if np.isfinite(rows).all():
        return None
    k = start + int(np.argmax(~np.isfinite(rows).all(axis=1)))
    if insane(A[e, start:k]).any():
        return None
    return non_finite(law, C[e, k].tolist()).at(k, k * h)


def _divergence(b: Batch, e: int, A: np.ndarray, U: np.ndarray, start: int, end: int, h: float,
                experiment: Any, *, failed_at: int | None = None) -> SimulationError | None:
    """sim.loop's _check_chunk for episode ``e``: its SimulationError, or None if sane."""
    finite = np.isfinite(b.bind("qpos")[e]).all() and np.isfinite(b.bind("qvel")[e]).all()
    if finite and not b.warning[e, :, 1].any():
        return None
    bad = insane(A[e, start:end]) | insane(U[e, start:end])
    if not bad.any() and failed_at is not None:
        qacc = b.bind("qacc")[e]
        return _failed(b, e, step=failed_at, qacc=qacc, h=h, experiment=experiment)
    k = start + int(np.argmax(bad)) if bad.any() else end - 1
    return _failed(b, e, step=k, qacc=A[e, k], h=h, experiment=experiment)


def _failed(b: Batch, e: int, *, step: int, qacc: np.ndarray, h: float,
            experiment: Any) -> SimulationError:
    """sim.loop.Simulation._fail for episode ``e``: the warning, the joint, the step."""
    m = experiment.robot.model
    counts = b.warning[e, :, 1]
    infos = b.warning[e, :, 0]
    warning = warning_names(counts)
    joint = diverged_joint(m, counts, infos, qacc)
    # MuJoCo's text of its warning, as its handler words it for the loop (the time of
    # the state that step started from: where the loop's first warning was raised).
    first = next((i for i in range(len(counts)) if counts[i]), None)
    what = ("non-finite state" if first is None else
            f"{mujoco.mju_warningText(first, int(infos[first]))} Time = {step * h:.4f}.")
    return SimulationError(what, step=step, time=step * h, joint=joint, warning=warning)
