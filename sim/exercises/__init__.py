"""Exercises: what each control law needs around the loop, and the checks of its outputs.

An exercise module defines ``Experiment(scenario, robot)`` with:

- ``controller``: the control law (sim.loop.Controller) built from the scenario;
- ``q0``, ``qdot0``: the full initial qpos / qvel (validated before any stepping);
- ``probes``: extra per-step signals to record (sim.loop.Probe), possibly empty;
- ``duration``: how long to run [s] (usually the scenario's);
- ``checks(traj)``: the list of sim.checks.Check of the run;
- ``metrics(traj)``: a dict of named numbers.

The module is chosen by the scenario's ``controller.type``; a new law adds a module
and a line here, with no edit to the loop or the CLI.
"""

from __future__ import annotations

import importlib
from typing import Any

_MODULES = {
    "min_energy_velocity": "sim.exercises.ex1",
    "min_energy_velocity_avoid": "sim.exercises.ex1",
    "stop_to_rest": "sim.exercises.ex2",
    "constrained_inverse_dynamics": "sim.exercises.ex3",
}


def create(scenario: Any, robot: Any) -> Any:
    """The Experiment for ``scenario`` on the compiled ``robot``."""
    module = importlib.import_module(_MODULES[scenario.controller.type])
    return module.Experiment(scenario, robot)
