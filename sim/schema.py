"""The leaf types of a scenario: the sections every exercise builds on, and the shared keys.

An exercise's config subclasses :class:`ControllerConfig` and its own sections subclass
:class:`Section` (sim.exercises.ex1's ``task`` and ``obstacle``); sim.scenario assembles
the whole schema from the registry's records. This module imports nothing of the
testbed but its leaf types (sim.params, sim.distributions), so that an exercise can
declare its schema without importing the scenario loader that assembles it.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from sim.distributions import check_form
from sim.params import PosVecN, VecN


class Frozen(BaseModel):
    """A schema that refuses unknown keys and, validated, is immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Section(Frozen):
    """Base of a scenario section (an exercise's own too).

    Unknown keys are refused, and a validated section is immutable.
    """


class Initial(Frozen):
    """Initial state; lengths are checked against the model when it is built."""

    q: VecN | None = None  # [rad | m] None: the robot's home (exercise 3: derived from A)
    qdot: VecN | None = None  # [rad/s | m/s] None: at rest


class ControllerConfig(Frozen):
    """Keys every controller section has.

    An exercise's config subclasses it and adds ``type: Literal["<its type>"]``
    (sim.exercises.ControllerType).
    """

    type: str  # the exercise's controller type: each config narrows it to its Literal
    # The law under test: "FILE.py:Class" (FILE relative to the scenario file) or
    # "package.module:Class" (sim.law); None: the exam's law of this type (controllers/).
    law: str | None = None


class Sweep(Frozen):
    """The draws of ``testbed sweep``: a distribution per dotted key (sim.distributions).

    ``params.B.1: {uniform: [0.8, 1.2]}`` and the like; the forms are checked here, the
    keys against the scenario when a sweep starts.
    """

    model_config = ConfigDict(extra="allow", frozen=True)

    # [rad/s | m/s] per joint: q0 uniform in the joint ranges, qdot0_i uniform in
    # [-qdot_max_i, qdot_max_i] (exercise 2)
    qdot_max: PosVecN | None = None
    defaults: bool = False  # draw the exercise's defaults (testbed grade's variants) first

    @model_validator(mode="after")
    def _forms(self) -> Sweep:
        for key, spec in (self.model_extra or {}).items():
            check_form(key, spec)
        return self


class MjcfModel(Frozen):
    """A robot from a plain MJCF file: ``model: {mjcf: robot.xml, plane: xz}``."""

    mjcf: str  # the file, relative to the scenario file
    plane: Literal["xy", "xz"]  # world plane of the exam's (x, y)
    name: str | None = None  # default: the file's stem


class Grading(Frozen):
    """How ``testbed grade --gradescope`` turns checks into points (a rubric).

    Each requirement or design check carries ``weights[name]`` points (default 1), shared
    between the scenario and the hidden variants in proportion to their number; model
    facts and answers carry none. The names are checked against the run's checks when
    the points are computed (sim.grading.gradescope).
    """

    weights: dict[str, Annotated[float, Field(ge=0, allow_inf_nan=False)]] = Field(
        default_factory=dict)  # check name -> points
    # Gradescope visibility of the total score, which counts the hidden variants too:
    # "after_published" hides it (and with it every test) until the grades are published.
    visibility: Literal["visible", "after_published"] = "visible"


class ExpectFail(Frozen):
    """The checks a scenario that runs a printed formula must fail, and no others."""

    fail: tuple[str, ...] = Field(min_length=1)  # check names

