"""Exercises: what each control law needs around the loop, and the checks of its outputs.

An exercise module defines ``Experiment(scenario, robot, law=None)`` with:

- ``law``: the law under test (sim.law contract), the exam's or a user's, and
  ``law_name``; ``controller``: it wrapped with its actuation (sim.loop.Controller);
- ``q0``, ``qdot0``: the full initial qpos / qvel (validated before any stepping);
- ``probes``: extra per-step signals to record (sim.loop.Probe), possibly empty;
- ``duration``: how long to run [s] (usually the scenario's);
- ``checks(traj)``: the list of sim.checks.Check of the run, each computed from what
  MuJoCo recorded and closed forms the law's code did not compute;
- ``metrics(traj)``: a dict of named numbers.

The module is chosen by the scenario's ``controller.type``; a new law adds a module
and a line here, with no edit to the loop or the CLI.
"""

from __future__ import annotations

import importlib
from typing import Any

# controller type -> (exercise module, the exam's law as a sim.law spec)
_MODULES = {
    "min_energy_velocity": ("sim.exercises.ex1",
                            "controllers.min_energy_velocity:MinEnergyVelocity"),
    "min_energy_velocity_avoid": ("sim.exercises.ex1",
                                  "controllers.obstacle_avoidance:ObstacleAvoidance"),
    "stop_to_rest": ("sim.exercises.ex2", "controllers.stop_to_rest:StopToRest"),
    "constrained_inverse_dynamics": (
        "sim.exercises.ex3",
        "controllers.constrained_inverse_dynamics:ConstrainedInverseDynamics"),
}


def builtin_law(controller_type: str) -> str:
    """The exam's law of a controller type, as a sim.law spec."""
    return _MODULES[controller_type][1]


def create(scenario: Any, robot: Any, *, law: Any = None) -> Any:
    """The Experiment for ``scenario`` on the compiled ``robot``.

    ``law`` (a sim.law.LawChoice) is the law under test, overriding the scenario's.
    """
    module = importlib.import_module(_MODULES[scenario.controller.type][0])
    return module.Experiment(scenario, robot, law=law)
