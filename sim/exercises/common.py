"""Helpers shared by the exercises: the initial state, validated against the model."""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.errors import ScenarioError


def initial_state(scenario: Any, robot: Any) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's initial (q, qdot) of the robot's joints, checked against the model.

    Raises:
        ScenarioError: missing q, wrong lengths, or q outside a joint's range.
    """
    n = robot.n
    src = scenario.source
    if scenario.initial.q is None:
        raise ScenarioError(f"expected {n} numbers, got none", source=src, key="initial.q")
    q = np.array(scenario.initial.q, dtype=float)
    if q.shape != (n,):
        raise ScenarioError(f"expected {n} numbers, got {len(q)}", source=src, key="initial.q")
    qdot = np.zeros(n) if scenario.initial.qdot is None else np.array(scenario.initial.qdot, float)
    if qdot.shape != (n,):
        raise ScenarioError(f"expected {n} numbers, got {len(qdot)}", source=src,
                            key="initial.qdot")
    check_in_range(q, robot, source=src, key="initial.q")
    return q, qdot


def check_in_range(q: np.ndarray, robot: Any, *, source: str, key: str) -> None:
    """Raise ScenarioError if some q[i] lies outside robot joint i's range."""
    for i, qi in enumerate(q):
        rng = robot.joint_range(i)
        if rng is not None and not rng[0] <= qi <= rng[1]:
            raise ScenarioError(
                f"item {i} ({robot.joints[i]}): expected a value in [{rng[0]:.6g}, {rng[1]:.6g}],"
                f" got {qi:.6g}", source=source, key=key)
