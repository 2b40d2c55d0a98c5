"""Many episodes of an exercise at once: mujoco.batch stepping, the law across episodes.

The one-at-a-time loop (sim.loop, sim.runner) steps one MjData and calls the law on it.
Here every episode is a row of one persistent ``mujoco.batch.Batch`` (one MjData per
episode, stepped on a thread pool), and the exam's law runs as (nsim, ...) numpy arrays
over the episodes, on the fields the batch computed for every episode; the per-step path
has no Python loop over episodes. What comes out is the loop's own record, one
``sim.loop.Trajectory`` per episode (the same fields, rows and signals), so the
exercise's ``Experiment.checks(traj)`` run on it unchanged; the tests hold the two
paths to 1e-9.

    from sim import batched
    if all(batched.supports(s) for s in scenarios):
        trajectories = batched.trajectories(scenarios)

- ``supports(scenario, law=None)``: a batched form exists for the scenario's exercise
  (its record's ``batched`` module, e.g. ``sim/exercises/ex1/batched.py``) and
  the law is the exam's (None, the scenario's own ``controller.law`` naming it, or its
  spec or class); a user's law has none.
- ``trajectories(scenarios, law=None, *, nthread=0)``: every episode stepped together.
  Episodes may differ in anything a scenario sets (parameters, initial state, obstacle,
  task, gains): each runs on its own compiled model (``Batch.set_models``). Episodes
  that cannot share a batch (another exercise or law, another model layout, timestep,
  integrator or control period) run in batches of their own; the order of the result
  is the order of ``scenarios``. Durations may differ: an episode stops stepping at its
  own end (``Batch.step(ids=...)`` steps the others).
- ``run_experiments(experiments, *, nthread=0)``: the same from built
  ``Experiment`` objects (sim.exercises), for a caller that keeps them for the checks.
- ``summaries(experiments, *, nthread=0, progress=None)``: the summaries-only mode, for
  a sweep of many long episodes (1000 x 25,000 steps): no trajectory is kept, only what
  the checks need (the exercise's ``Summaries``, fed after every step; the Experiment's
  ``checks_from(summary)`` gives the checks). Its memory does not grow with the number
  of steps: the commands, accelerations and controls of the last ``CHECK_EVERY`` steps
  only, to place a failure at its step. ``summarizes(scenario, keys, ...)`` tells
  whether a sweep drawing ``keys`` can use it (the exercise's batched form decides).

Each batched step is mj_step followed by the velocity stage at the new state, so that
the law sees what the loop's law sees after mj_step1. MuJoCo's autoreset is disabled
in every model (sim.model.build, checked here as in sim.loop.Simulation); the warning
counters and the finiteness of the state and of the commands are read every
``CHECK_EVERY`` steps (sim.loop's, as its bound on a sane value and its test of a bad
row), and a failure raises SimulationError naming the episode.

An exercise's batched form (the module its record names, e.g.
sim/exercises/ex1/batched.py) has ``supports(scenario)``, ``group_key(experiment)`` and
``Episodes(experiments, batch, model)``; optionally ``Episodes.recorder(Q, V, C, U, A,
S)``, which returns what writes a step's rows of the run itself (``before(j, command)``
after the control, ``after(j)`` after the step: the rows the copies and the signals'
reads here would write; e.g. one compiled kernel each); for the summaries-only mode also
``summarizes(scenario, keys, *, defaults)`` and ``Summaries(experiments, batch, model)``
(``step(j, command)`` after step j, ``result()``).
"""

from __future__ import annotations

import contextlib
import importlib
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from sim import memory_budget, registry
from sim.batched import columns
from sim.errors import ScenarioError, SimulationError
from sim.law_loading import LawChoice, label_of
from sim.loop import CHECK_EVERY, Progress, Trajectory, insane, row_widths, warning_names
from sim.runner import build_robot
from sim.scenario import Scenario, load

_NONE = mujoco.mjtStage.mjSTAGE_NONE.value
_VEL = mujoco.mjtStage.mjSTAGE_VEL.value


@dataclass(frozen=True)
class Signal:
    """A per-step signal of the batched run, recorded as the loop's probe of that name.

    Attributes:
        name: key in Trajectory.signals (the exercise's probe's name).
        shape: shape of one sample.
        after: read after the step (a force of the step just taken) rather than before
            it (the state the step starts from, or the law's last diagnostics).
        read: () -> (nsim, *shape) values (or (nsim,) for shape (1,)).
    """

    name: str
    shape: tuple[int, ...]
    after: bool
    read: Callable[[], np.ndarray]


def _module(controller_type: str) -> Any:
    """The batched form of the exercise owning ``controller_type``, or None.

    An exercise's record names it (sim.exercises.Exercise.batched): a module with
    ``supports(scenario)``, ``group_key(experiment)`` and ``Episodes(experiments,
    batch, model)``, as sim/exercises/ex1/batched.py.
    """
    exercise = registry.find(controller_type)
    if exercise is None or exercise.batched is None:
        return None
    return importlib.import_module(exercise.batched)


def supports(scenario: Scenario, law: LawChoice = None) -> bool:
    """Whether ``trajectories`` can run the scenario: a batched form of its law exists.

    True when the scenario's exercise has a batched form, the law under test is the
    exam's (``law`` None and the scenario names no other, or ``law`` is the exam's spec
    or class) and the exercise's batched form takes the scenario (exercise 3: no joint
    ranges, whose limit forces the batched normal force cannot tell from the line's).
    """
    kind = scenario.controller.type
    module = _module(kind)
    if module is None:
        return False
    builtin = registry.builtin_law(kind)
    choice = law if law is not None else scenario.controller.law
    if choice is not None:
        label = choice if isinstance(choice, str) else label_of(choice)
        if label != builtin:
            return False
    return bool(module.supports(scenario))


def trajectories(scenarios: Sequence[Scenario | str], law: LawChoice = None, *,
                 nthread: int = 0) -> list[Trajectory]:
    """Run every scenario with the exam's law, many at once; one Trajectory each.

    Args:
        scenarios: the episodes (Scenario objects or scenario files).
        law: the law under test; only the exam's has a batched form (``supports``).
        nthread: threads of each batch (0: all CPUs).

    Raises:
        ValueError: a scenario ``supports`` refuses.
        ScenarioError: bad input in some scenario, named as ``testbed run`` names it.
        SimulationError: a MuJoCo warning or a non-finite state in some episode (its
            index in ``scenarios`` is in the message).
    """
    scs = [s if isinstance(s, Scenario) else load(s) for s in scenarios]
    for i, sc in enumerate(scs):
        if not supports(sc, law):
            raise ValueError(f"episode {i} ({sc.name}): no batched form of its law "
                             f"(controller type {sc.controller.type}, law "
                             f"{law or sc.controller.law or 'built-in'})")
    robots: dict[str, Any] = {}
    experiments = []
    for sc in scs:
        key = _model_key(sc)
        if key not in robots:
            robots[key] = build_robot(sc)
        experiments.append(registry.create(sc, robots[key], law=law))
    return run_experiments(experiments, nthread=nthread)


def _model_key(sc: Scenario) -> str:
    """What sim.model.build reads of a scenario: equal keys give the same model."""
    section = sc.section("obstacle")
    obstacle = None if section is None else section.model_dump(mode="json")
    model = sc.model if isinstance(sc.model, str) else sc.model.model_dump(mode="json")
    return json.dumps([model, sc.robot_params.model_dump(mode="json"), obstacle,
                       sc.timestep, sc.integrator], sort_keys=True)


def _layout(m: mujoco.MjModel) -> tuple[int, ...]:
    """The sizes an MjData of ``m`` has: models with equal layouts can share a batch."""
    return tuple(int(getattr(m, f)) for f in (
        "nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "nsite", "neq", "nmocap",
        "nsensordata", "nuserdata", "narena", "nM", "nD", "nB"))


def run_experiments(experiments: Sequence[Any], *, nthread: int = 0) -> list[Trajectory]:
    """One Trajectory per built Experiment (sim.exercises), the episodes stepped together.

    The experiments' laws must be the exam's (the batched forms are built from them).
    Experiments that cannot share a batch run in batches of their own.
    """
    out: list[Any] = [None] * len(experiments)
    for members in _groups(experiments):
        with _named_episode(members):
            trajs = _run_group([experiments[i] for i in members], nthread=nthread)
        for i, tr in zip(members, trajs, strict=True):
            out[i] = tr
    return out


def summarizes(scenario: Scenario, keys: Sequence[str], *, defaults: bool,
               law: LawChoice = None) -> bool:
    """Whether a sweep of ``scenario`` drawing ``keys`` can run in the summaries-only mode.

    The law must have a batched form (``supports``), the scenario no ``answers:`` (they
    are checked apart), and the exercise's batched form must summarize a run and take
    these draws (``summarizes``: the episodes then share the scenario's model, so one
    compiled robot serves them all).
    """
    if not supports(scenario, law) or scenario.answers:
        return False
    module = _module(scenario.controller.type)
    return hasattr(module, "Summaries") and bool(
        module.summarizes(scenario, tuple(keys), defaults=defaults))


def summaries(experiments: Sequence[Any], *, nthread: int = 0,
              progress: Progress | None = None) -> list[Any]:
    """The exercise's Summary of each built Experiment, the episodes stepped together.

    No trajectory is kept: the exercise's ``Summaries`` reads the batch after every step,
    and the memory is that of the batch and of ``CHECK_EVERY`` steps of commands.

    Args:
        experiments: the episodes (the exam's law; their exercise's batched form has
            ``Summaries``).
        nthread: threads of each batch (0: all CPUs).
        progress: called with the episodes just finished, a fraction while they step.

    Raises:
        SimulationError: a MuJoCo warning or a non-finite value in some episode.
    """
    out: list[Any] = [None] * len(experiments)
    for members in _groups(experiments):
        with _named_episode(members):
            got = _run_group([experiments[i] for i in members], nthread=nthread,
                             summaries=True, progress=progress)
        for i, s in zip(members, got, strict=True):
            out[i] = s
    return out


def _groups(experiments: Sequence[Any]) -> list[list[int]]:
    """The indices of the experiments that can share a batch, group by group."""
    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, exp in enumerate(experiments):
        sc = exp.scenario
        mod = _module(sc.controller.type)
        if mod is None:
            raise ValueError(f"episode {i} ({sc.name}): exercise of controller type "
                             f"{sc.controller.type} has no batched form")
        key = (mod.__name__, mod.group_key(exp), _layout(exp.robot.model), sc.timestep,
               sc.integrator, sc.steps_per_control)
        groups.setdefault(key, []).append(i)
    return list(groups.values())


@contextlib.contextmanager
def _named_episode(members: list[int]) -> Iterator[None]:
    """A SimulationError of a group names the episode by its index among the caller's."""
    try:
        yield
    except SimulationError as exc:
        local = getattr(exc, "episode", 0)
        exc.episode = members[local]  # type: ignore[attr-defined]
        exc.args = (str(exc).replace(f"episode {local}:", f"episode {members[local]}:", 1),)
        raise


def _run_group(experiments: Sequence[Any], *, nthread: int, summaries: bool = False,
               progress: Progress | None = None) -> list[Any]:
    """Step one batch of compatible experiments: the loop's Trajectory of each, or its Summary.

    With ``summaries``, nothing is recorded beyond the last ``CHECK_EVERY`` steps (to
    place a failure); the exercise's Summaries reads the batch after each step.
    """
    first = experiments[0]
    sc = first.scenario
    models, ends = _schedule(experiments)
    m = models[0]
    nsim = len(experiments)
    h = float(m.opt.timestep)
    n_steps = int(ends.max())
    spc = sc.steps_per_control
    if not summaries:
        widths = row_widths(m, first.probes, first.controller)
        memory_budget.check_fits(sc, n_steps, [w * nsim for w in widths.values()])

    b, (qpos, qvel, ctrl, qacc) = _started(m, models, experiments, nthread)
    module = _module(sc.controller.type)
    episodes = module.Episodes(experiments, b, m)
    names = [p.name for p in first.probes]
    if [s.name for s in episodes.signals] != names:
        raise AssertionError(f"batched signals {[s.name for s in episodes.signals]} are not the "
                             f"loop's probes {names}")
    episodes.reset()

    nq, nv, nu, nc = m.nq, m.nv, m.nu, episodes.command_size
    # Recorded rows: every step's, or (summaries) the last CHECK_EVERY steps' only. The
    # arrays are step-major, (rows, nsim, ...): a step's record is one contiguous block
    # per field, written by one copy (an episode-major array would scatter it over nsim
    # pages); each Trajectory's fields are views of column e. Their memory is mapped
    # before the loop (sim.batched.columns), not page by page inside it.
    rows = CHECK_EVERY if summaries else n_steps
    U = columns.empty((rows, nsim, nu))
    A = columns.empty((rows, nsim, nv))
    C = columns.empty((rows, nsim, nc))
    summary = module.Summaries(experiments, b, m) if summaries else None
    if summary is None:
        Q = columns.empty((n_steps + 1, nsim, nq))
        V = columns.empty((n_steps + 1, nsim, nv))
        S = {s.name: columns.empty((n_steps, nsim, *s.shape)) for s in episodes.signals}
        before = [(s.read, S[s.name], (nsim, *s.shape)) for s in episodes.signals if not s.after]
        after = [(s.read, S[s.name], (nsim, *s.shape)) for s in episodes.signals if s.after]
    # The exercise's own writer of the rows, if it has one (None: the copies below).
    rec = episodes.recorder(Q, V, C, U, A, S) if summary is None and hasattr(
        episodes, "recorder") else None
    step = b.step
    command = np.zeros((nsim, nc))
    start = 0
    # The episodes still stepping (None: all); each stops at its own end.
    changes = set(ends.tolist())
    ids: np.ndarray | None = None
    # A diverging episode's law may overflow: _check_chunk names the episode. The state
    # is set once for the loop: entering np.errstate costs microseconds at every step.
    with np.errstate(all="ignore"):
        for j in range(n_steps):
            r = j - start if summary is not None else j  # the step's recorded row
            if j in changes:
                active = np.flatnonzero(ends > j)
                ids = None if len(active) == nsim else active
            if summary is None and rec is None:
                Q[j] = qpos
                V[j] = qvel
            if j % spc == 0:
                command = episodes.control()  # writes ctrl
            if rec is not None:
                rec.before(j, command)
            else:
                C[r] = command
                if summary is None:
                    for read, out, shape in before:
                        out[j] = read().reshape(shape)
            step(ids=ids, stage=_VEL)
            if rec is not None:
                rec.after(j)
            else:
                U[r] = ctrl
                A[r] = qacc
                if summary is None:
                    for read, out, shape in after:
                        out[j] = read().reshape(shape)
                else:
                    summary.step(j, command)
            if j + 1 - start == CHECK_EVERY or j + 1 == n_steps:
                first_row = 0 if summary is not None else start
                _check_chunk(b, qpos, qvel, C, A, U, ends, start, j + 1, h, first_row=first_row)
                if progress is not None:
                    progress(nsim * (j + 1 - start) / n_steps)
                start = j + 1
            if summary is None and j + 1 in changes:  # the final state of the episodes ending here
                done = ends == j + 1
                Q[j + 1, done] = qpos[done]
                V[j + 1, done] = qvel[done]
    if summary is not None:
        return list(summary.result())
    t = h * np.arange(n_steps + 1)  # each episode starts at t = 0 (Simulation.reset)
    trajs = []
    for e in range(nsim):
        n = int(ends[e])
        trajs.append(Trajectory(timestep=h, t=t[:n + 1].copy(), q=Q[:n + 1, e],
                                qdot=V[:n + 1, e], ctrl=U[:n, e], qacc=A[:n, e],
                                command=C[:n, e], signals={k: v[:n, e] for k, v in S.items()}))
    return trajs



def _schedule(experiments: Sequence[Any]) -> tuple[list[mujoco.MjModel], np.ndarray]:
    """The episodes' models and each one's number of steps, for one batch of them.

    Raises:
        ValueError: the first model does not disable autoreset (divergence is hidden).
    """
    models = [e.robot.model for e in experiments]
    if not models[0].opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET:
        raise ValueError("the model must disable autoreset, or divergence is hidden")
    ends = np.array([int(round(e.duration / e.scenario.timestep)) for e in experiments])
    return models, ends


def _started(m: mujoco.MjModel, models: Sequence[mujoco.MjModel], experiments: Sequence[Any],
             nthread: int) -> tuple[mjbatch.Batch, tuple[np.ndarray, ...]]:
    """A batch of the experiments at t = 0, as Simulation.reset, and its bound fields.

    mj_forward at each initial state, checked by ``_check_initial``; the fields bound
    are qpos, qvel, ctrl and qacc, in that order.
    """
    b = mjbatch.Batch(m, nsim=len(experiments), nthread=nthread, persistent=True)
    if any(model is not m for model in models):
        b.set_models(models)
    qpos, qvel, ctrl, qacc = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("qacc")
    b.reset(stage=_NONE)
    qpos[:] = np.array([e.q0 for e in experiments])
    qvel[:] = np.array([e.qdot0 for e in experiments])
    b.forward()
    _check_initial(b, experiments)
    return b, (qpos, qvel, ctrl, qacc)

def _check_initial(b: mjbatch.Batch, experiments: Sequence[Any]) -> None:
    """The initial states MuJoCo flags are bad input, as sim.runner.prepare reports them."""
    warned = b.warning[:, :, 1].any(axis=1)
    if not warned.any():
        return
    e = int(np.argmax(warned))
    names = [mujoco.mjtWarning(i).name.removeprefix("mjWARN_")
             for i in range(b.warning.shape[1]) if b.warning[e, i, 1]]
    raise ScenarioError(f"expected an initial state MuJoCo accepts, got MuJoCo warning "
                        f"{', '.join(names)} (episode {e})", source=experiments[e].scenario.source,
                        key="initial")


def _check_chunk(b: mjbatch.Batch, qpos: np.ndarray, qvel: np.ndarray, C: np.ndarray, A: np.ndarray,
                 U: np.ndarray, ends: np.ndarray, start: int, end: int, h: float, *,
                 first_row: int) -> None:
    """Raise SimulationError for the first episode with a warning or a non-finite value.

    Steps [start, end) were taken since the last check, recorded in rows
    [first_row, first_row + end - start) of C, A and U ((rows, nsim, ...), step-major);
    the failing step is the first
    with a non-finite command or an insane acceleration or control (sim.loop.insane, as
    the loop places it), else ``end``.
    """
    rows = slice(first_row, first_row + end - start)
    if not b.warning[:, :, 1].any() and np.isfinite(qpos.sum() + qvel.sum()) \
            and np.isfinite(C[rows].sum()):
        return
    # The commands of an episode past its end (computed, never applied) do not count.
    ran = (start + np.arange(end - start))[:, None] < ends[None, :]  # (end - start, nsim)
    commands = np.where(ran[:, :, None], C[rows], 0.0)
    warned = b.warning[:, :, 1].any(axis=1)
    bad = (warned | ~np.isfinite(qpos).all(axis=1) | ~np.isfinite(qvel).all(axis=1)
           | ~np.isfinite(commands).all(axis=(0, 2)))
    if not bad.any():
        return
    e = int(np.argmax(bad))
    bad_rows = ~np.isfinite(commands[:, e]).all(axis=1) | insane(A[rows, e]) | insane(U[rows, e])
    step = start + int(np.argmax(bad_rows)) if bad_rows.any() else end
    warning = warning_names(b.warning[e, :, 1])
    what = "a non-finite command" if not np.isfinite(commands[:, e]).all() else \
        "warning" if warning else "non-finite state"
    exc = SimulationError(f"episode {e}: {what} within steps {start}..{end}", step=step,
                          time=step * h, warning=warning)
    exc.episode = e  # type: ignore[attr-defined]
    raise exc
