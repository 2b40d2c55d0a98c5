"""Scenario files: YAML loaded with ``yaml.safe_load`` and validated by one schema.

A scenario names a robot (``model``), overrides the exam's symbols (``params``),
sets the initial state, the controller and the task, and how long to simulate.
Every error found is reported at once, each with its key path::

    scenarios/ex3.yaml: params.B: expected 2 numbers, got 3
"""

from __future__ import annotations

import copy
import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar, Union

import yaml
from pydantic import (
    BaseModel,
    Field,
    ValidationError,
    create_model,
    field_validator,
)

from sim import plugins, registry, robots
from sim.errors import ScenarioError
from sim.params import Positive, RobotParams
from sim.robots import RobotDefinition
from sim.schema import (  # the leaf types, also sim.scenario's public names
    ControllerConfig,
    ExpectFail,
    Frozen,
    Grading,
    Initial,
    MjcfModel,
    Section,
    Sweep,
)

if TYPE_CHECKING:
    from sim.registry import Exercise

P = TypeVar("P", bound=RobotParams)
C = TypeVar("C", bound=ControllerConfig)

__all__ = ["ControllerConfig", "ExpectFail", "Grading", "Initial", "MjcfModel", "Scenario",
           "Section", "Sweep", "apply_overrides", "load", "loads", "parse", "schema"]


class Scenario(Frozen):
    """One validated scenario file.

    The keys below are common to every exercise; ``controller`` and the exercise's own
    sections (exercise 1's ``task`` and ``obstacle``) come from its record in
    sim.exercises: :func:`parse` validates a file with the schema assembled for its
    exercise, a subclass of this one.
    """

    name: str = ""  # defaults to the file's stem
    description: str = ""
    # "pass", or {fail: [names]}: it runs a printed formula the errata show wrong, and
    # exactly these checks must fail (``testbed check`` counts it as expected then).
    expect: Literal["pass"] | ExpectFail = "pass"
    # "exam": the law follows the exam's design, and its closed forms are checked too;
    # "own": a law of another design, judged by the task's requirements only.
    design: Literal["exam", "own"] = "exam"
    # The user's answers, quantity -> expression or number(s): {q_f: "q0 + T*qdot0/3"},
    # {tau_0: [185.78, 28.65]}; checked against the derivation (sim.symbolic.answers), or
    # for design: own against what the user's law did in the run.
    answers: dict[str, Any] | None = None
    errata: tuple[str, ...] = ()  # ids of errata.md entries this scenario shows
    # Plug-in files (relative to this file) that register robots or exercises (sim.plugins)
    plugins: tuple[str, ...] = ()
    # A robot of the registry (sim.robots) by name, or a plain MJCF file
    model: str | MjcfModel
    params: dict[str, Any] = Field(default_factory=dict)  # validated per model below
    initial: Initial = Initial()
    controller: ControllerConfig  # the exercise's config (its subclass), by controller.type
    sweep: Sweep | None = None  # bounds of the random initial states of ``testbed sweep``
    grading: Grading | None = None  # the points of ``testbed grade --gradescope``
    duration: Positive  # [s]
    timestep: Positive = 1e-3  # [s]
    control_period: Positive | None = None  # [s] None: every timestep
    integrator: Literal["euler", "implicitfast"] = "euler"
    source: str = ""  # the file it was read from (set by the loader)

    if TYPE_CHECKING:  # an exercise's sections are attributes of its assembled schema
        def __getattr__(self, name: str) -> Any: ...

    @field_validator("model")
    @classmethod
    def _known_model(cls, value: Any) -> Any:
        if isinstance(value, str) and value not in robots.names():
            raise ValueError(f"unknown model {value!r}; expected one of "
                             f"{', '.join(robots.names())}, or {{mjcf: FILE.xml, plane: xy | xz}}")
        return value

    @field_validator("expect", mode="before")
    @classmethod
    def _expect_form(cls, value: Any) -> Any:
        if value == "pass" or isinstance(value, dict | ExpectFail):
            return value
        raise ValueError(f"expected 'pass' or {{fail: [check names]}}, got {value!r}")

    def model_copy(self, *, update: Mapping[str, Any] | None = None,
                   deep: bool = False) -> Scenario:
        """A copy with ``update`` applied, validated as a file is (errors name the key).

        Raises:
            ScenarioError: the updated scenario is not valid.
        """
        copy = super().model_copy(update=update, deep=deep)
        if not update:
            return copy
        return parse(copy.model_dump(mode="json", exclude={"source"}), source=self.source)

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A copy with dotted keys set, ``{"params.l1": 0.5, "controller.T": 2.0}``.

        Validated as a file is; a mapping value is merged into the section it names.

        Raises:
            ScenarioError: an override makes the scenario invalid (the key is named).
        """
        data = self.model_dump(mode="json", exclude={"source"}, exclude_defaults=True)
        data["name"] = self.name
        return parse(apply_overrides(data, overrides), source=self.source)

    @property
    def expected_failures(self) -> tuple[str, ...]:
        """Names of the checks that must fail (empty when the scenario must pass)."""
        return self.expect.fail if isinstance(self.expect, ExpectFail) else ()

    @property
    def robot(self) -> RobotDefinition:
        """The robot's record (sim.robots.RobotDefinition)."""
        return robots.resolve(self.model, source=self.source)

    @property
    def robot_name(self) -> str:
        """The robot's name (a registered name, or an MJCF file's)."""
        return self.model if isinstance(self.model, str) else self.robot.name

    @property
    def robot_params(self) -> RobotParams:
        """The validated parameter set of ``model`` (the robot's own RobotParams subclass)."""
        return self.robot.validate_params(self.params)

    def config_as(self, kind: type[C]) -> C:
        """``controller``, which an exercise reads as its own config class.

        Raises:
            ScenarioError: the controller section is of another exercise's class.
        """
        if not isinstance(self.controller, kind):
            raise ScenarioError(f"{self.source}: controller: expected a {kind.__name__}, got "
                                f"type {self.controller.type!r}")
        return self.controller

    def params_as(self, kind: type[P]) -> P:
        """:attr:`robot_params`, which an exercise made for one robot reads as its class.

        Raises:
            ScenarioError: the scenario's robot has another parameter set (``model`` is
                named), e.g. an exercise of the PR run on another robot.
        """
        params = self.robot_params
        if not isinstance(params, kind):
            raise ScenarioError(f"{self.source}: model: expected a robot whose parameters are "
                                f"{kind.__name__}, got {self.robot_name} "
                                f"({type(params).__name__})")
        return params

    @property
    def exercise(self) -> Exercise:
        """The exercise's record (sim.exercises.Exercise)."""
        return registry.of(self)

    def section(self, name: str) -> Any:
        """The exercise's section ``name`` (``task``...), or None when absent."""
        return getattr(self, name, None)

    def __reduce__(self) -> Any:
        # The assembled schema is made at run time: a copy for another process (a sweep's
        # pool, Ray) is the same data validated again there, plug-in files included.
        return (_restore, (self.model_dump(mode="json", exclude={"source"}), self.source))

    @property
    def n_steps(self) -> int:
        """Number of physics steps in ``duration``."""
        return int(round(self.duration / self.timestep))

    @property
    def steps_per_control(self) -> int:
        """Physics steps per control period."""
        if self.control_period is None:
            return 1
        return int(round(self.control_period / self.timestep))


def _restore(data: dict[str, Any], source: str) -> Scenario:
    return parse(data, source=source)


_SCHEMAS: dict[tuple[str | None, int], type[Scenario]] = {}


def schema(exercise: Any = None) -> type[Scenario]:
    """The scenario schema of ``exercise`` (a sim.exercises.Exercise).

    Assembled from its record: its controller configs and its sections. None: every
    exercise's at once (the schema that names an unknown controller type).
    """
    key = (None if exercise is None else exercise.name, registry.generation())
    cls = _SCHEMAS.get(key)
    if cls is not None:
        return cls
    chosen = registry.all_exercises() if exercise is None else (exercise,)
    configs = tuple(c.config for e in chosen for c in e.controllers.values())
    controller: Any = (Annotated[Union[configs], Field(discriminator="type")]  # noqa: UP007
                       if len(configs) > 1 else configs[0])
    sections: dict[str, Any] = {}
    for e in chosen:
        for name, annotation in e.sections.items():
            sections.setdefault(name, (annotation, None))
    cls = create_model(f"Scenario_{key[0] or 'any'}", __base__=Scenario,
                       controller=(controller, ...), **sections)
    _SCHEMAS[key] = cls
    return cls


def _message(err: dict[str, Any]) -> tuple[str, str]:
    """(key path, plain message) of one pydantic error."""
    types = registry.controller_types()
    loc = [str(x) for x in err["loc"] if str(x) not in types]
    loc = [x for x in loc if x not in ("str", "MjcfModel")] if loc[:1] == ["model"] else loc
    key = ".".join(loc)
    kind = err["type"]
    msg = str(err["msg"]).removeprefix("Value error, ")
    got = err.get("input")
    if kind == "extra_forbidden":
        msg = "unknown key"
    elif kind == "missing":
        msg = "missing required key"
    elif kind == "union_tag_invalid":
        tag = (err.get("ctx") or {}).get("tag", got)
        msg = f"unknown controller type {tag!r}; expected one of {', '.join(types)}"
    elif kind == "union_tag_not_found":
        msg = f"missing 'type'; expected one of {', '.join(types)}"
    elif kind == "literal_error":
        msg = f"{msg}, got {got!r}"
    elif kind in {"greater_than", "greater_than_equal", "finite_number", "float_parsing",
                  "float_type", "bool_type", "bool_parsing", "string_type", "dict_type",
                  "model_type", "model_attributes_type"}:
        msg = f"{msg}, got {got!r}"
    return key, msg


def _suggest(key: str, allowed: list[str]) -> str:
    last = key.rsplit(".", 1)[-1]
    close = difflib.get_close_matches(last, allowed, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _allowed_keys(loc: tuple[Any, ...], data: Any, cls: type[Scenario]) -> list[str]:
    """Keys the schema accepts at the parent of ``loc``, for 'did you mean'."""
    types = registry.controller_types()
    schema: Any = cls
    node = data
    for part in loc[:-1]:
        if str(part) in types:
            continue
        field = getattr(schema, "model_fields", {}).get(str(part))
        if field is None:
            return []
        node = node.get(part, {}) if isinstance(node, dict) else {}
        ann = field.annotation
        if str(part) == "controller" and isinstance(node, dict):
            ann = _controller_class(node.get("type"))
        if str(part) == "params":
            model = data.get("model") if isinstance(data, dict) else None
            ann = robots.get(model).params if model in robots.names() else None
        args = getattr(ann, "__args__", None)
        if args:
            ann = next((a for a in args if hasattr(a, "model_fields")), ann)
        schema = ann
    return list(getattr(schema, "model_fields", {}))


def _controller_class(kind: Any) -> Any:
    exercise = registry.find(kind)
    return None if exercise is None else exercise.controllers[kind].config


def _owner_message(key: str, exercise: Any) -> str | None:
    """'a section of exercise X' when an unknown top-level key is another exercise's."""
    for other in registry.all_exercises():
        if key in other.sections and other is not exercise:
            here = f" of exercise {exercise.name}" if exercise is not None else ""
            return (f"a section of exercise {other.name} (controller types "
                    f"{', '.join(other.controllers)}), not{here}")
    return None


def _errors(exc: ValidationError, data: Any, cls: type[Scenario], exercise: Any = None,
            prefix: tuple[Any, ...] = ()) -> list[str]:
    lines = []
    for details in exc.errors():
        err: dict[str, Any] = dict(details)
        err["loc"] = prefix + tuple(err["loc"])
        key, msg = _message(err)
        if err["type"] == "extra_forbidden":
            owner = _owner_message(key, exercise) if len(err["loc"]) == 1 else None
            msg = owner or msg + _suggest(
                key, [k for k in _allowed_keys(err["loc"], data, cls) if k != "type"])
        lines.append(f"{key}: {msg}" if key else msg)
    return lines


def parse(data: Any, *, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping; raise ScenarioError listing every problem.

    The scenario's plug-in files (``plugins``) are imported first; the schema is then the
    one of the exercise owning ``controller.type`` (sim.exercises).
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"expected a mapping of keys at the top level, got {type(data).__name__}",
                            source=source)
    files = data.get("plugins", ())
    if not isinstance(files, list | tuple) or not all(isinstance(f, str) for f in files):
        raise ScenarioError(f"expected a list of Python files, got {files!r}", source=source,
                            key="plugins")
    plugins.load_files(files, source=source)
    controller = data.get("controller")
    exercise = registry.find(controller.get("type") if isinstance(controller, dict) else None)
    cls = schema(exercise)
    problems: list[str] = []
    scenario = None
    try:
        scenario = cls.model_validate({**data, "source": source})
    except ValidationError as exc:
        problems += _errors(exc, data, cls, exercise)
    model = data.get("model")
    params = data.get("params", {})
    robot = None
    if isinstance(model, str) and model in robots.names():
        robot = robots.get(model)
    elif isinstance(model, dict) and scenario is not None:
        try:
            robot = scenario.robot
        except ScenarioError as exc:
            problems.append(f"{exc.key or 'model'}: {exc.message}")
    if robot is not None:
        if not isinstance(params, dict):
            problems.append(f"params: expected a mapping, got {type(params).__name__}")
        else:
            try:
                robot.params.model_validate(params)
            except ValidationError as exc:
                problems += _errors(exc, data, cls, exercise, prefix=("params",))
    if problems:
        raise ScenarioError("; ".join(dict.fromkeys(problems)), source=source)
    assert scenario is not None
    if not scenario.name:  # not model_copy: that would validate all over again
        scenario = BaseModel.model_copy(scenario, update={"name": Path(source).stem})
    _check_timing(scenario)
    return scenario


# Most physics steps a scenario may ask for: beyond 2^53 a float step count is no longer
# a whole number, and far before it no run fits in memory (sim.memory_budget refuses it).
MAX_STEPS = 2**53


def _check_timing(s: Scenario) -> None:
    ratio = s.duration / s.timestep
    if not ratio <= MAX_STEPS:  # also inf (1e300 / 1e-300)
        # The timestep is to blame when the duration would be fine at a 0.1 ms step.
        key = "timestep" if s.duration / 1e-4 <= MAX_STEPS else "duration"
        raise ScenarioError(
            f"expected at most {MAX_STEPS:.3g} timesteps, got {s.duration:g} s / "
            f"{s.timestep:g} s = {ratio:.3g} steps", source=s.source, key=key)
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise ScenarioError(
            f"expected a whole number of timesteps ({s.timestep:g} s), got {s.duration:g} s",
            source=s.source, key="duration")
    if s.control_period is not None:
        k = s.control_period / s.timestep
        if not k <= MAX_STEPS or abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
            raise ScenarioError(
                f"expected a whole multiple of timestep {s.timestep:g} s, got {s.control_period:g} s",
                source=s.source, key="control_period")


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` (a scenario mapping) with dotted keys set, e.g. ``{"params.l1": 0.5}``.

    A mapping value is merged into the mapping already there; anything else replaces it.
    """
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        *parents, last = str(key).split(".")
        node = out
        for part in parents:
            child = node.get(part)
            if not isinstance(child, dict):
                child = node[part] = {}
            node = child
        if isinstance(value, Mapping) and isinstance(node.get(last), dict):
            node[last] = {**node[last], **value}
        else:
            node[last] = value
    return out


def load(path: str | Path) -> Scenario:
    """Read and validate one scenario file; every failure is a ScenarioError."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError("no such file", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read: {exc}", source=source) from None
    return loads(text, source=source)


def loads(text: str, *, source: str) -> Scenario:
    """Validate the text of a scenario file ``source`` (read once by the caller)."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{where}not valid YAML: {problem}", source=source) from None
    return parse(data, source=source)
