"""Helpers of the exercises' variant draws (each exercise's ``variants.py``).

A draw maps (the scenario's mapping, the validated scenario, a generator) to a new
mapping: a hidden variant of ``testbed grade`` and the default draw of a sweep
(sim.grading.variants validates it and sets it up). u(a, b) is uniform.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from sim.errors import ScenarioError

if TYPE_CHECKING:
    from sim.params import RobotParams
    from sim.scenario import Scenario

Draw = Callable[[dict[str, Any], "Scenario", np.random.Generator], dict[str, Any]]


def u(rng: np.random.Generator, a: float, b: float) -> float:
    """A uniform draw in [a, b)."""
    return float(rng.uniform(a, b))


def whole_steps(value: float, timestep: float) -> float:
    """``value`` [s] rounded to a whole number (at least 1) of timesteps."""
    return max(1, round(value / timestep)) * timestep


def robot_params(p: dict[str, Any], scenario: Scenario, base: RobotParams,
                 rng: np.random.Generator) -> None:
    """The robot's own variation of its parameters (sim.robots.RobotDefinition.vary)."""
    vary = scenario.robot.vary
    if vary is not None:
        p.update(vary(base, rng))


def with_time(out: dict[str, Any], scenario: Scenario, T: float) -> None:
    """Set controller.T and a duration as much longer than T as the scenario's."""
    h = scenario.timestep
    T_base = float(out["controller"].get("T", 2.0))
    out["controller"]["T"] = T
    out["duration"] = whole_steps(T + max(0.0, scenario.duration - T_base), h)


def defaults(scenario: Scenario) -> Draw:
    """The default distributions of the scenario's exercise: its hidden variants' draw.

    ``testbed sweep`` uses it for a scenario without a ``sweep:`` section (or with
    ``defaults: true``), so that a sweep and a grade vary the same data by the same
    ranges: the exercise record's ``variants``.

    Raises:
        ScenarioError: the exercise has no draw.
    """
    draw_one = scenario.exercise.variants_function()
    if draw_one is None:
        raise ScenarioError(f"no default distributions for controller type "
                            f"{scenario.controller.type!r}", source=scenario.source,
                            key="controller.type")
    return cast(Draw, draw_one)
