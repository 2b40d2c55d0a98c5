"""Run one scenario: build, validate, step, check. The CLI and the tests call this."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim import exercises
from sim.checks import Check
from sim.errors import ScenarioError
from sim.loop import Simulation, Trajectory
from sim.model import Robot, build
from sim.scenario import Scenario, load


@dataclass
class Result:
    """Everything one run produced.

    Attributes:
        scenario: the validated scenario.
        robot: the compiled robot.
        trajectory: the recorded time series.
        checks: analytic vs simulated, in the exercise's order.
        metrics: named numbers of the run.
        interrupted: Ctrl-C cut the run short (checks are then of the partial run).
    """

    scenario: Scenario
    robot: Robot
    trajectory: Trajectory
    checks: list[Check]
    metrics: dict[str, float] = field(default_factory=dict)
    interrupted: bool = False

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def as_expected(self) -> bool:
        """The outcome matches the scenario's ``expect`` (pass, or fail for as-printed)."""
        return self.passed == (self.scenario.expect == "pass")

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``testbed run --json``."""
        return {
            "scenario": self.scenario.name,
            "passed": self.passed,
            "expect": self.scenario.expect,
            "checks": [c.as_dict() for c in self.checks],
            "metrics": {k: _number(v) for k, v in self.metrics.items()},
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
    experiment: Any
    simulation: Simulation


def prepare(scenario: Scenario) -> Prepared:
    """Build the model and the experiment; every input error is raised here."""
    try:
        robot = build(scenario.model, scenario.robot_params, obstacle=scenario.obstacle,
                      timestep=scenario.timestep, integrator=scenario.integrator)
    except ScenarioError as exc:
        if exc.source is None:  # name the scenario file when the model did not
            raise ScenarioError(str(exc), source=scenario.source) from None
        raise
    experiment = exercises.create(scenario, robot)
    simulation = Simulation(robot.model, steps_per_control=scenario.steps_per_control)
    simulation.reset(experiment.q0, experiment.qdot0)
    return Prepared(scenario=scenario, robot=robot, experiment=experiment, simulation=simulation)


def run(scenario: Scenario | str | Path) -> Result:
    """Run a scenario (or a scenario file) headless and check it."""
    if not isinstance(scenario, Scenario):
        scenario = load(scenario)
    p = prepare(scenario)
    exp = p.experiment
    n_steps = int(round(exp.duration / scenario.timestep))
    traj = p.simulation.run(exp.controller, n_steps, probes=exp.probes)
    return Result(
        scenario=scenario,
        robot=p.robot,
        trajectory=traj,
        checks=list(exp.checks(traj)),
        metrics=dict(exp.metrics(traj)),
        interrupted=p.simulation.interrupted,
    )
