"""Helpers shared by the exercises: the initial state, validated against the model."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sim import exercises, law_loading
from sim.errors import ScenarioError

if TYPE_CHECKING:
    from sim.model import Robot
    from sim.scenario import Scenario


def initial_state(scenario: Scenario, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's initial (q, qdot) of the robot's joints, checked against the model.

    ``initial.q`` left out is the robot's ``home`` (its RobotDefinition's, else the
    model's keyframe named ``home``); ``initial.qdot`` left out is zero.

    Raises:
        ScenarioError: missing q (and the robot has no home), wrong lengths, or q outside
            a joint's range.
    """
    n = robot.n
    src = scenario.source
    given = scenario.initial.q if scenario.initial.q is not None else home(robot)
    if given is None:
        raise ScenarioError(f"expected {n} numbers, got none (the robot has no home "
                            "configuration)", source=src, key="initial.q")
    q = np.array(given, dtype=float)
    if q.shape != (n,):
        raise ScenarioError(f"expected {n} numbers, got {len(q)}", source=src, key="initial.q")
    qdot = np.zeros(n) if scenario.initial.qdot is None else np.array(scenario.initial.qdot, float)
    if qdot.shape != (n,):
        raise ScenarioError(f"expected {n} numbers, got {len(qdot)}", source=src,
                            key="initial.qdot")
    check_in_range(q, robot, source=src, key="initial.q")
    return q, qdot


def home(robot: Robot) -> tuple[float, ...] | None:
    """The robot's home configuration of its joints, or None when it has none.

    Its RobotDefinition's ``home``, else the qpos of the robot's joints in the model's
    keyframe named ``home`` (an MJCF file's ``<key name="home" .../>``).
    """
    definition = getattr(robot, "definition", None)
    if definition is not None and definition.home is not None:
        return tuple(float(x) for x in definition.home)
    import mujoco

    m = robot.model
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key < 0:
        return None
    qpos = m.key_qpos[key]
    return tuple(float(qpos[m.joint(name).qposadr[0]]) for name in robot.joints)


def check_in_range(q: np.ndarray, robot: Robot, *, source: str | None, key: str | None) -> None:
    """Raise ScenarioError if some q[i] lies outside robot joint i's range."""
    for i, qi in enumerate(q):
        rng = robot.joint_range(i)
        if rng is not None and not rng[0] <= qi <= rng[1]:
            raise ScenarioError(
                f"item {i} ({robot.joints[i]}): expected a value in [{rng[0]:.6g}, {rng[1]:.6g}],"
                f" got {qi:.6g}", source=source, key=key)


def make_setup(scenario: Scenario, robot: Robot, q0: Any, qdot0: Any) -> dict[str, Any]:
    """The ``setup`` a law is built with (sim.law): the scenario's data as plain values.

    Keys: ``model`` (the robot's name), ``params`` (every exam symbol, defaults filled),
    ``controller`` (the scenario's section, defaults filled), each of the exercise's own
    sections (exercise 1: ``task``, ``obstacle``; None when absent), ``initial``
    (``q``, ``qdot`` of the robot's joints: the state the run starts from),
    ``timestep``, ``control_period`` [s] and ``duration`` [s].
    """

    def plain(section: Any) -> Any:
        return None if section is None else section.model_dump(mode="json")

    return {
        "model": robot.name,
        "params": robot.params.model_dump(mode="json"),
        "controller": plain(scenario.controller),
        **{name: plain(scenario.section(name)) for name in scenario.exercise.sections},
        "initial": {"q": [float(x) for x in q0], "qdot": [float(x) for x in qdot0]},
        "timestep": float(scenario.timestep),
        "control_period": float(scenario.timestep) * scenario.steps_per_control,
        "duration": float(scenario.duration),
    }


def law_under_test(scenario: Scenario, robot: Robot, choice: Any, setup: dict[str, Any]
                   ) -> tuple[Any, str]:
    """The law instance of the run and its name.

    The law is ``choice`` (a sim.law_loading.LawChoice), else the scenario's ``controller.law``,
    else the exam's law of the controller type.

    Raises:
        ScenarioError: the law cannot be loaded (exit 2).
        sim.law.LawError: the law raised in its constructor (exit 3).
    """
    factory, name = law_loading.resolve(choice, scenario_law=scenario.controller.law,
                                builtin=exercises.builtin_law(scenario.controller.type),
                                source=scenario.source)
    return law_loading.instantiate(factory, robot.model, setup), name
