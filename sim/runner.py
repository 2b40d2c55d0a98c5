"""Run one scenario: build, validate, step, check. The CLI and the tests call this."""

from __future__ import annotations

import dataclasses
import re
import warnings
from collections.abc import Generator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim import memory_budget, plugins, registry
from sim.checks import Check
from sim.diagnosis import Diagnosis, diagnose
from sim.errors import ScenarioError, SimulationError
from sim.law import LawError
from sim.law_loading import LawChoice, label_of
from sim.loop import Simulation, Trajectory, drive, row_widths
from sim.model import Robot, build
from sim.scenario import Scenario, load
from sim.table import format_table


@dataclass
class Result:
    """Everything one run produced.

    Attributes:
        scenario: the validated scenario.
        robot: the compiled robot.
        trajectory: the recorded time series.
        checks: analytic vs simulated, in the exercise's order.
        metrics: named numbers of the run.
        interrupted: Ctrl-C cut the run short: the trajectory is what was run, and
            there are no checks.
        failure: the simulation failed (diverged, or the law failed): message, step,
            time [s], joint and MuJoCo warning (and the law's file:line and what it
            returned); the trajectory is then the rows before the failing step and there
            are no checks. None for a run that went to its end.
        law: the law that ran, ``module:Class`` or ``FILE.py:Class``.
        dropped: the exam-design checks left out for ``design: own``.
        name: the name of the run's results: the scenario's, or ``<scenario>--<law>``
            for a law given by the caller (``testbed run --law``), so that a user's law
            never overwrites the scenario's own results.
        diagnosis: for a run that failed a check or stopped, which term of the exam's
            law its commands differ by (sim.diagnosis.Diagnosis; advice, never a check);
            None for a run that passed or was interrupted.
    """

    scenario: Scenario
    robot: Robot
    trajectory: Trajectory
    checks: list[Check]
    metrics: dict[str, float] = field(default_factory=dict)
    interrupted: bool = False
    failure: dict[str, Any] | None = None
    law: str = ""
    dropped: list[str] = field(default_factory=list)
    name: str = ""
    diagnosis: Diagnosis | None = None

    def __post_init__(self) -> None:
        if not self.name:
            self.name = self.scenario.name

    @property
    def passed(self) -> bool:
        """Every check passed, and the run went to its end (not failed, not interrupted)."""
        return self.failure is None and not self.interrupted and all(c.passed for c in self.checks)

    @property
    def failed_checks(self) -> list[str]:
        """Names of the checks that failed, in the table's order."""
        return [c.name for c in self.checks if not c.passed]

    @property
    def as_expected(self) -> bool:
        """The outcome matches the scenario's ``expect``.

        ``pass``: every check passed. ``{fail: [names]}``: exactly those checks failed,
        no other. A failed or interrupted simulation is never as expected.
        """
        expected = self.scenario.expected_failures
        if not expected:
            return self.passed
        return (self.failure is None and not self.interrupted
                and set(self.failed_checks) == set(expected))

    def table(self) -> str:
        """The checks as the aligned text table ``testbed run`` prints (sim.table)."""
        return format_table(self)

    def to_dataframe(self) -> Any:
        """The run's time series as a pandas DataFrame, one row per step.

        Columns: ``t``, ``q[i]``, ``qdot[i]`` (the state the step started from),
        ``command[i]``, ``ctrl[i]``, ``qacc[i]`` and each signal's entries. pandas is not a
        dependency of the testbed: this needs it installed.
        """
        import pandas as pd

        tr = self.trajectory
        n = tr.n_steps
        cols: dict[str, np.ndarray] = {"t": tr.t[:n]}
        for name, values in (("q", tr.q[:n]), ("qdot", tr.qdot[:n]), ("command", tr.command),
                             ("ctrl", tr.ctrl), ("qacc", tr.qacc), *tr.signals.items()):
            flat = np.asarray(values, float).reshape(n, -1)
            cols.update({f"{name}[{i}]": flat[:, i] for i in range(flat.shape[1])})
        return pd.DataFrame(cols)

    def check(self, name: str) -> Check:
        """The check called ``name``.

        Raises:
            KeyError: no check of that name (the message lists them).
        """
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check {name!r}; checks: {', '.join(c.name for c in self.checks)}")

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``testbed run --json``."""
        return {
            "scenario": self.scenario.name,
            "name": self.name,
            "passed": self.passed,
            "expect": (self.scenario.expect if isinstance(self.scenario.expect, str)
                       else {"fail": list(self.scenario.expected_failures)}),
            "as_expected": self.as_expected,
            "design": self.scenario.design,
            "law": self.law,
            "dropped_design_checks": self.dropped,
            "checks": [c.as_dict() for c in self.checks],
            "metrics": {k: _number(v) for k, v in self.metrics.items()},
            "interrupted": self.interrupted,
            "failure": self.failure,
            "diagnosis": None if self.diagnosis is None else self.diagnosis.as_dict(),
        }


def _number(v: Any) -> Any:
    a = np.asarray(v, dtype=float)
    if a.ndim:
        return a.tolist()
    x = float(a)
    return x if np.isfinite(x) else None


@dataclass
class Prepared:
    """A scenario ready to step: nothing has been simulated yet."""

    scenario: Scenario
    robot: Robot
    experiment: Any  # the exercise's Experiment (sim.registry.Experiment and its own fields)
    simulation: Simulation


def build_robot(scenario: Scenario) -> Robot:
    """The scenario's robot (sim.model.build); its errors name the scenario file first.

    Raises:
        ScenarioError: bad parameters, or the MJCF file MuJoCo could not load or refused
            (then its file and MuJoCo's message follow the scenario's).
    """
    src = scenario.source
    try:
        # MuJoCo's compile reports a warning about the model at qpos0 as a Python
        # UserWarning (two lines on stderr, with a source line). The loop checks the
        # actual initial state right after, with MuJoCo's own text if it is flagged.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return build(scenario.robot, scenario.robot_params, obstacle=scenario.section("obstacle"),
                         timestep=scenario.timestep, integrator=scenario.integrator)
    except ScenarioError as exc:
        if exc.source == src:
            raise
        # Name the scenario file first (the model's file, if any, after it).
        named = ScenarioError(str(exc), source=src)
        named.key = exc.key
        raise named from None
    except ArithmeticError as exc:  # e.g. l**2 of a length near the float range's end
        raise ScenarioError(f"expected parameters whose inertias are finite numbers, got "
                            f"{exc}", source=src, key="params") from None


def prepare(scenario: Scenario, *, law: LawChoice = None) -> Prepared:
    """Build the model and the experiment; every input error is raised here.

    Args:
        scenario: the validated scenario.
        law: the law under test, overriding ``controller.law``: a spec
            ``"FILE.py:Class"`` (relative to the working folder) or
            ``"package.module:Class"``, or a factory ``(model, setup) -> law``.

    Raises:
        ScenarioError: anything wrong with the input, naming the scenario file first
            (then the MJCF file and MuJoCo's message when MuJoCo refused the model), or
            a law that cannot be loaded.
        sim.law.LawError: the law raised in its constructor.
    """
    src = scenario.source
    robot = build_robot(scenario)
    if scenario.answers:
        answer_checks(scenario)  # an unknown name or a bad expression: exit 2 before any step
    with plugins.guard(scenario.exercise, "set-up", source=src):
        experiment = registry.create(scenario, robot, law=law)
    simulation = Simulation(robot.model, steps_per_control=scenario.steps_per_control)
    try:
        simulation.reset(experiment.q0, experiment.qdot0)
    except SimulationError as exc:  # MuJoCo flags the state before any step: bad input
        text = str(exc).split(": ", 1)[-1]
        raise ScenarioError(f"expected an initial state MuJoCo accepts, got MuJoCo warning "
                            f"{exc.warning or 'none'} (joint {exc.joint}): {text}",
                            source=src, key="initial") from None
    return Prepared(scenario=scenario, robot=robot, experiment=experiment, simulation=simulation)


def failed_result(scenario: Scenario, robot: Robot, exc: SimulationError,
                  law: str = "") -> Result:
    """The Result of a run that failed: what was run before the failing step, no checks.

    The exercises' checks compare a finished run with closed forms; on a diverged,
    truncated run they would compare nothing meaningful, so there are none.
    """
    traj = exc.trajectory
    if traj is None:  # nothing recorded: the initial state alone
        m = robot.model
        traj = Trajectory(timestep=m.opt.timestep, t=np.zeros(1), q=np.zeros((1, m.nq)),
                          qdot=np.zeros((1, m.nv)), ctrl=np.zeros((0, m.nu)),
                          qacc=np.zeros((0, m.nv)))
    failure = {"message": str(exc), "step": exc.step, "time": exc.time, "joint": exc.joint,
               "warning": exc.warning}
    if isinstance(exc, LawError):
        failure.update({"law": exc.where, "returned": exc.returned or None})
    return Result(scenario=scenario, robot=robot, trajectory=traj, checks=[], failure=failure,
                  law=law)


def run(scenario: Scenario | str | Path, *, law: LawChoice = None,
        overrides: Mapping[str, Any] | None = None, diagnosis: bool = True) -> Result:
    """Run a scenario (or a scenario file) headless and check it.

    ``stepwise`` run to its end (sim.loop.drive): see there for the arguments and errors.
    """
    return drive(stepwise(scenario, law=law, overrides=overrides, diagnosis=diagnosis))


def stepwise(scenario: Scenario | str | Path, *, law: LawChoice = None,
             overrides: Mapping[str, Any] | None = None, diagnosis: bool = True
             ) -> Generator[Simulation, None, Result]:
    """``run``, one control period at a time (sim.loop.Simulation.steps).

    The scenario is prepared at the first resume; then it yields its Simulation before
    the law's reset and before each law call, and returns the checked Result.

    Args:
        scenario: a Scenario or the path of a scenario file.
        law: the law under test instead of the scenario's (see ``prepare``).
        overrides: dotted scenario keys to set, ``{"params.l1": 0.5}``, validated as a
            file is (Scenario.with_overrides).
        diagnosis: diagnose a run that fails or stops (sim.diagnosis; a few hundred
            evaluations of the exam's law): False leaves ``Result.diagnosis`` None.

    Raises:
        ScenarioError: bad input, before any stepping (a law that cannot be loaded too).
        SimulationError: the simulation failed (sim.law.LawError: the law failed); its
            ``result`` is the failed run (``failed_result``), to record and report.
    """
    if not isinstance(scenario, Scenario):
        scenario = load(scenario)
    if overrides:
        scenario = scenario.with_overrides(overrides)
    try:
        p = prepare(scenario, law=law)
    except LawError as exc:  # the law raised in its constructor: no step was run
        robot = build_robot(scenario)
        exc.result = failed_result(scenario, robot, exc, law=law_label(scenario, law))
        exc.result.name = run_name(scenario, law)
        if diagnosis:
            exc.result.diagnosis = Diagnosis("", None, (), "the law raised when it was built: "
                                             "no step was run, there is no command to compare")
        raise
    exp = p.experiment
    n_steps = int(round(exp.duration / scenario.timestep))
    # Every step is kept in memory: a run that cannot be is refused before any step.
    memory_budget.check_fits(scenario, n_steps, row_widths(p.robot.model, exp.probes, exp.controller))
    try:
        traj = yield from p.simulation.steps(exp.controller, n_steps, probes=exp.probes)
    except SimulationError as exc:
        exc.result = failed_result(scenario, p.robot, exc, law=exp.law_name)
        exc.result.name = run_name(scenario, law)
        if diagnosis:
            exc.result.diagnosis = diagnose(exp, exc.result.trajectory, scenario)
        raise
    if p.simulation.interrupted:
        # Ctrl-C: the exercises' checks read the run at T and at its end, which a cut
        # run has not reached; it keeps what was run, for the recording, and no checks.
        return Result(scenario=scenario, robot=p.robot, trajectory=traj, checks=[],
                      interrupted=True, law=exp.law_name, name=run_name(scenario, law))
    return judged(p, traj, law=law, diagnosis=diagnosis)


def judged(p: Prepared, traj: Trajectory, *, law: LawChoice = None,
           diagnosis: bool = True) -> Result:
    """The checked Result of a prepared scenario's run that went to its end (``traj``).

    ``stepwise``'s last part, shared with a judge that steps the run another way
    (sim.grading.batched_judge: many variants on one mujoco.batch).
    """
    scenario, exp = p.scenario, p.experiment
    with plugins.guard(scenario.exercise, "checks", source=scenario.source):
        checks = list(exp.checks(traj))
        metrics = dict(exp.metrics(traj))
    dropped: list[str] = []
    if scenario.design == "own":
        dropped = [c.name for c in checks if c.kind == "design"]
        checks = [c for c in checks if c.kind != "design"]
    if scenario.answers:
        own = exp.answer_values(traj) if scenario.design == "own" else None
        checks += answer_checks(scenario, simulated=own)
    result = Result(
        scenario=scenario,
        robot=p.robot,
        trajectory=traj,
        checks=checks,
        metrics=metrics,
        law=exp.law_name,
        dropped=dropped,
        name=run_name(scenario, law),
    )
    if diagnosis and not result.passed:
        # After the checks, from the recorded run alone: it cannot change a verdict.
        result.diagnosis = diagnose(exp, traj, scenario)
    return result


def run_name(scenario: Scenario, law: LawChoice) -> str:
    """``<scenario>`` or, for a law given by the caller, ``<scenario>--<file>-<Class>``."""
    if law is None:
        return scenario.name
    target, _, cls = law_label(scenario, law).rpartition(":")
    stem = Path(target).stem if target.endswith(".py") else target
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{stem}-{cls}").strip("_")
    return f"{scenario.name}--{slug}"


def answer_checks(scenario: Scenario, *, simulated: Mapping[str, Any] | None = None
                  ) -> list[Check]:
    """The checks of the scenario's ``answers:``, kind "answer" (sim.symbolic.answers).

    Against the derivation at the scenario's data; with ``simulated`` (a law of its own
    design, ``design: own``) the answers it names are compared with the run instead.

    Raises:
        ScenarioError: an unknown quantity, or an expression that does not parse or uses
            unknown symbols, naming ``answers.<name>`` after the scenario file.
    """
    from sim.symbolic.answers import check_answers, data_from_scenario  # sympy, on first answers

    try:
        problem, data = data_from_scenario(scenario)
        checks = check_answers(problem, scenario.answers or {}, data, simulated=simulated)
    except ScenarioError as exc:
        raise ScenarioError(str(exc), source=scenario.source) from None
    return [dataclasses.replace(c, kind="answer") for c in checks]


def law_label(scenario: Scenario, law: LawChoice) -> str:
    """How a run's law is named in results: the override, the scenario's, or built-in."""
    if isinstance(law, str):
        return law
    if law is not None:
        return label_of(law)
    return scenario.controller.law or registry.builtin_law(scenario.controller.type)
