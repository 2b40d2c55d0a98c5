"""The exercise registry: every exercise is one record, an Exercise.

(sim.exercises re-exports it, where a plug-in imports it; the modules of the judge's
loop import it from here, so that sim.exercises, which imports the loop, is not
imported by it.)

An exercise brings a control problem to the loop. Its record names:

- its controller types (the scenario's ``controller.type``), each with its config schema
  and the exam's law for it (a sim.law spec);
- its own scenario sections (exercise 1 owns ``task`` and ``obstacle``), validated only
  in its scenarios: the scenario schema (sim.scenario) is assembled from these records;
- its ``Experiment`` class (the Protocol below), which builds the law under test and
  checks the run;
- the exam's law of each controller type split into its terms (a sim.diagnosis.Reference),
  which the Experiment evaluates at recorded states (``terms(traj, rows)``): a failing
  law is told which term its commands differ by; the Experiment may also offer the
  report its reference curves (``reference_curves(traj)``, sim.curves);
- where it has them: the hidden variants of ``testbed grade`` (and the default draws of
  a sweep), its problem for a scenario's ``answers:`` (sim.symbolic.answers.Answers),
  its gymnasium environments, its batched form (sim.batched).

Each built-in exercise is a package of its own, sim/exercises/ex1/, ex2/ and ex3/, laid
out as a plug-in is: ``exercise.py`` (its config, sections, experiment, checks and
``EXERCISE`` record), ``variants.py``, ``answers.py``, ``batched.py``, ``env.py`` and
``vector_env.py``.
A new one is registered with :func:`register`, from a plug-in (sim.plugins: a
scenario's ``plugins: [file.py]`` or an entry point in the group ``testbed.exercises``).
The record is the only index: nothing outside an exercise's package names it, branches
on its name or keeps a table keyed by it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from sim import plugins
from sim.diagnosis import Reference
from sim.errors import ScenarioError

if TYPE_CHECKING:
    from sim.model import Robot
    from sim.scenario import Scenario
    from sim.symbolic.answers import Answers

ENTRY_POINT_GROUP = "testbed.exercises"
BUILTIN = ("sim.exercises.ex1", "sim.exercises.ex2", "sim.exercises.ex3")


@runtime_checkable
class Experiment(Protocol):
    """What the runner needs of an exercise around the loop, for one scenario.

    Built as ``Experiment(scenario, robot, *, law=None)``: ``robot`` is the compiled
    sim.model.Robot, ``law`` a sim.law.LawChoice overriding the scenario's. The
    constructor validates the set-up (raising sim.errors.ScenarioError, exit 2) and
    builds the law under test (sim.exercises.common.law_under_test).

    Attributes:
        law: the law under test (the sim.law contract).
        law_name: its label, for tables and file names.
        controller: the law with its actuation, as the loop calls it (sim.loop.Controller).
        q0: full initial qpos (model.nq,).
        qdot0: full initial qvel (model.nv,).
        probes: extra per-step signals to record (sim.loop.Probe), possibly empty.
        duration: how long to run [s] (usually the scenario's).
    """

    law: Any
    law_name: str
    controller: Any
    q0: np.ndarray
    qdot0: np.ndarray
    probes: Any
    duration: float

    def checks(self, traj: Any) -> list[Any]:
        """The run's sim.checks.Check list.

        Each compares MuJoCo's record with a closed form the law's code did not compute,
        and has a kind (requirement, design, model, answer).
        """
        ...

    def metrics(self, traj: Any) -> dict[str, float]:
        """Named numbers of the run, reported beside the checks."""
        ...


class Diagnosable(Protocol):
    """An Experiment whose exercise declares the terms of its law (Exercise.diagnosis).

    It may also have ``reference_curves(traj) -> list[sim.curves.Curve]``: what the
    report draws beside the recorded series, with the bands of the checks.
    """

    def terms(self, traj: Any, rows: np.ndarray) -> Mapping[str, np.ndarray]:
        """Each declared term (id -> (len(rows), command size)) at the states ``rows``.

        From the judge's own closed forms (sim.analytic) and MuJoCo's quantities at the
        recorded states, never from the law's code.
        """
        ...


@dataclass(frozen=True)
class ControllerType:
    """One ``controller.type`` of an exercise.

    Attributes:
        config: the pydantic schema of the controller section; it must declare
            ``type: Literal["<name>"]`` and subclass sim.scenario.ControllerConfig (which
            gives every section its ``law`` key).
        law: the exam's law for it, a sim.law spec ("package.module:Class").
    """

    config: type[Any]
    law: str


@dataclass(frozen=True)
class Environment:
    """A gymnasium environment an exercise offers (registered by sim.envs).

    Attributes:
        entry_point: "module:Class" of the environment.
        vector_entry_point: "module:Class" of a native vector env, or None.
    """

    entry_point: str
    vector_entry_point: str | None = None


@dataclass(frozen=True)
class Exercise:
    """One exercise of the registry.

    Attributes:
        name: short name ("ex1"), for messages and the grading report.
        title: one line saying what it is.
        controllers: controller type -> ControllerType.
        experiment: the Experiment class, or "module:Class" (imported when first run).
        sections: top-level scenario key -> its annotation (a schema or ``Schema | None``;
            absent keys are None).
        variants: the hidden variants of ``testbed grade`` and the default draws of a
            sweep: ``(data, scenario, rng) -> data`` (sim.draws.Draw), or
            "module:function"; None: the exercise has none.
        answers: its problem for a scenario's ``answers:`` (sim.symbolic.answers.Answers),
            or "module:NAME" (imported when first used: sympy); None: it has none.
        environments: gymnasium id -> Environment.
        batched: the module of its batched form (many episodes in one mujoco.batch,
            the exam's laws across episodes: sim.batched), or None: it has none.
        diagnosis: controller type -> the terms of its law (sim.diagnosis.Reference),
            evaluated by the Experiment's ``terms`` (the Diagnosable protocol); a type
            without an entry gets no diagnosis.
        source: the file that registered it (for messages).
    """

    name: str
    title: str
    controllers: Mapping[str, ControllerType]
    experiment: type[Any] | str
    sections: Mapping[str, Any] = field(default_factory=dict)
    variants: Callable[..., Any] | str | None = None
    answers: Answers | str | None = None
    environments: Mapping[str, Environment] = field(default_factory=dict)
    batched: str | None = None
    diagnosis: Mapping[str, Reference] = field(default_factory=dict)
    source: str = ""

    def experiment_class(self) -> type[Any]:
        """The Experiment class (imported on first use when given as a string)."""
        return plugins.attribute(self.experiment)

    def variants_function(self) -> Callable[..., Any] | None:
        """The variants function, or None."""
        return None if self.variants is None else plugins.attribute(self.variants)

    def answers_problem(self) -> Answers | None:
        """Its problem for a scenario's ``answers:``, or None."""
        return None if self.answers is None else plugins.attribute(self.answers)


_REGISTRY: dict[str, Exercise] = {}
_loaded = False
_generation = 0  # bumped on every change, so assembled schemas know they are stale


def register(exercise: Exercise, *, replace: bool = False) -> Exercise:
    """Add ``exercise`` to the registry and return it.

    Raises:
        ValueError: the name or one of its controller types is registered already by
            another exercise (and ``replace`` is False), or a config lacks ``type``.
    """
    global _generation
    _load()
    for ctype, entry in exercise.controllers.items():
        if "type" not in getattr(entry.config, "model_fields", {}):
            raise ValueError(f"controller type {ctype!r}: its config must declare "
                             f"type: Literal[{ctype!r}]")
        owner = find(ctype)
        if owner is not None and owner.name != exercise.name and not replace:
            raise ValueError(f"controller type {ctype!r} belongs to exercise {owner.name!r} already")
    old = _REGISTRY.get(exercise.name)
    if old is not None and old != exercise and not replace:
        raise ValueError(f"an exercise named {exercise.name!r} is registered already"
                         f"{f' (by {old.source})' if old.source else ''}")
    _REGISTRY[exercise.name] = exercise
    _generation += 1
    return exercise


def unregister(name: str) -> None:
    """Remove an exercise (for tests and notebooks that redefine one)."""
    global _generation
    if _REGISTRY.pop(name, None) is not None:
        _generation += 1


def generation() -> int:
    """A number that changes whenever the registry does."""
    _load()
    return _generation


def all_exercises() -> tuple[Exercise, ...]:
    """Every registered exercise."""
    _load()
    return tuple(_REGISTRY.values())


def get(name: str) -> Exercise:
    """The exercise registered as ``name`` (KeyError if none)."""
    _load()
    return _REGISTRY[name]


def find(controller_type: Any) -> Exercise | None:
    """The exercise owning ``controller_type``, or None."""
    _load()
    if not isinstance(controller_type, str):
        return None
    for exercise in _REGISTRY.values():
        if controller_type in exercise.controllers:
            return exercise
    return None


def exam_exercises() -> tuple[str, ...]:
    """The names of the exam's own exercises (the built-in ones, not a plug-in's)."""
    _load()
    return tuple(importlib.import_module(m).EXERCISE.name for m in BUILTIN)


def controller_types() -> tuple[str, ...]:
    """Every registered controller type."""
    return tuple(t for e in all_exercises() for t in e.controllers)


def of(scenario: Scenario) -> Exercise:
    """The exercise of a validated scenario."""
    exercise = find(scenario.controller.type)
    if exercise is None:  # a scenario validated before its exercise was unregistered
        raise ScenarioError(f"unknown controller type {scenario.controller.type!r}",
                            source=scenario.source, key="controller.type")
    return exercise


def builtin_law(controller_type: str) -> str:
    """The exam's law of a controller type, as a sim.law spec."""
    exercise = find(controller_type)
    if exercise is None:
        raise KeyError(controller_type)
    return exercise.controllers[controller_type].law


def create(scenario: Scenario, robot: Robot, *, law: Any = None) -> Any:
    """The Experiment for ``scenario`` on the compiled ``robot``.

    ``law`` (a sim.law.LawChoice) is the law under test, overriding the scenario's.
    """
    return of(scenario).experiment_class()(scenario, robot, law=law)


def _load() -> None:
    """Register the built-in exercises, then those of installed plug-ins (once)."""
    global _loaded, _generation
    if _loaded:
        return
    _loaded = True
    for module in BUILTIN:
        exercise = importlib.import_module(module).EXERCISE
        _REGISTRY.setdefault(exercise.name, exercise)
    for exercise in plugins.entry_point_objects(ENTRY_POINT_GROUP, Exercise):
        if all(find(t) is None for t in exercise.controllers):
            _REGISTRY.setdefault(exercise.name, exercise)
    _generation += 1
