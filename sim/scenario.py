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
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from sim.errors import ScenarioError
from sim.params import PARAMS, NonNegative, Positive, PosVecN, Vec2, VecN


class _Schema(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Initial(_Schema):
    """Initial state; lengths are checked against the model when it is built."""

    q: VecN | None = None  # [rad | m] None: the controller derives it (exercise 3)
    qdot: VecN | None = None  # [rad/s | m/s] None: at rest


class Obstacle(_Schema):
    """A circular obstacle in the plane of the RPR (exercise 1)."""

    center: Vec2  # [m]
    radius: Positive  # [m]
    # What the run must show about the body and the obstacle (checked): "clear"
    # (min_clearance >= min_clearance below), "collision" (the law ignores the obstacle and the
    # run reports that the rods crossed it); None: clearance reported as metrics only.
    outcome: Literal["clear", "collision"] | None = None
    # [m] the clearance "clear" must keep over the run: touching (0) is not clear
    min_clearance: Positive = 1e-3


class Task(_Schema):
    """End-effector task of exercise 1: p_d(t) = p(0) + pdot_d t."""

    pdot_d: Vec2  # [m/s]
    # [m] bound on max_t |p_d(t) - p(t)| (checked); None: tracking reported as a metric only
    max_tracking_error: Positive | None = None


# --- Controllers: one schema per control law, selected by ``type``. -----------------


class _ControllerConfig(_Schema):
    """Keys every controller section has."""

    # The law under test: "FILE.py:Class" (FILE relative to the scenario file) or
    # "package.module:Class" (sim.law); None: the exam's law of this type (controllers/).
    law: str | None = None


class MinEnergyVelocityConfig(_ControllerConfig):
    """Exercise 1 [i], eq. (2): qdot_r = J_M# (pdot_d + kp (p_d - p))."""

    type: Literal["min_energy_velocity"]
    kp: NonNegative = 0.0  # [1/s] task-space position gain; 0: the exam's open-loop value
    kv: Positive = 200.0  # [1/s] bandwidth of the low-level joint velocity loop
    sigma_min: Positive = 1e-4  # below this singular value of J M^-1 J^T: damped solve
    damping: Positive = 1e-3  # damping of that solve


class MinEnergyVelocityAvoidConfig(MinEnergyVelocityConfig):
    """Exercise 1 [ii], eq. (6): adds alpha (I - J_M# J) grad H_obs."""

    type: Literal["min_energy_velocity_avoid"]  # type: ignore[assignment]
    alpha: NonNegative = 1.0  # step size of the null-space gradient term
    # Footnote 2: where the closest link switches (or two links are within switch_tol of
    # each other), grad H_obs is taken by central differences of step fd_step.
    switch_tol: Positive = 1e-3  # [m]
    fd_step: Positive = 1e-3  # [rad | m]


class StopToRestConfig(_ControllerConfig):
    """Exercise 2: tau = M u + c + g with the cubic state-to-rest plan, eq. (10)-(15)."""

    type: Literal["stop_to_rest"]
    T: Positive  # [s] motion time
    A_max: PosVecN | None = None  # [rad/s^2] per-joint acceleration bounds
    scale_time: bool = False  # apply the minimum uniform time scaling k before running
    formulas: Literal["corrected", "printed"] = "corrected"  # printed: eq. (13)-(16) as printed
    # The k of scale_time: None follows ``formulas``; "printed" applies the printed k of
    # (16) to the corrected law, which shows E9 on its own.
    time_scaling: Literal["corrected", "printed"] | None = None


class Sweep(_Schema):
    """Random initial states of ``testbed sweep``: q uniform in the joint ranges."""

    qdot_max: PosVecN  # [rad/s | m/s] per joint: qdot0_i uniform in [-qdot_max_i, qdot_max_i]


class ConstrainedInverseDynamicsConfig(_ControllerConfig):
    """Exercise 3: constrained inverse dynamics (25) with zero constraint force."""

    type: Literal["constrained_inverse_dynamics"]
    T: Positive = 2.0  # [s] motion time from A to B
    timing: Literal["path_cubic", "q2_cubic"] = "path_cubic"
    formulas: Literal["corrected", "printed"] = "corrected"  # printed: F(q0), vdot_d as printed


ControllerConfig = Annotated[
    MinEnergyVelocityConfig
    | MinEnergyVelocityAvoidConfig
    | StopToRestConfig
    | ConstrainedInverseDynamicsConfig,
    Field(discriminator="type"),
]
# type -> schema, for messages and "did you mean"; the union above is what validates.
_CONTROLLER_CLASSES: dict[str, type[_Schema]] = {
    "min_energy_velocity": MinEnergyVelocityConfig,
    "min_energy_velocity_avoid": MinEnergyVelocityAvoidConfig,
    "stop_to_rest": StopToRestConfig,
    "constrained_inverse_dynamics": ConstrainedInverseDynamicsConfig,
}
CONTROLLER_TYPES = tuple(_CONTROLLER_CLASSES)


class ExpectFail(_Schema):
    """The checks a scenario that runs a printed formula must fail, and no others."""

    fail: tuple[str, ...] = Field(min_length=1)  # check names


class Scenario(_Schema):
    """One validated scenario file."""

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
    model: Literal["rpr", "pr_segment", "planar3r"]
    params: dict[str, Any] = Field(default_factory=dict)  # validated per model below
    initial: Initial = Initial()
    obstacle: Obstacle | None = None
    controller: ControllerConfig
    task: Task | None = None
    sweep: Sweep | None = None  # bounds of the random initial states of ``testbed sweep``
    duration: Positive  # [s]
    timestep: Positive = 1e-3  # [s]
    control_period: Positive | None = None  # [s] None: every timestep
    integrator: Literal["euler", "implicitfast"] = "euler"
    source: str = ""  # the file it was read from (set by the loader)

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
    def robot_params(self) -> Any:
        """The validated parameter set of ``model`` (an instance from sim.params)."""
        return PARAMS[self.model].model_validate(self.params)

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


def _message(err: dict[str, Any]) -> tuple[str, str]:
    """(key path, plain message) of one pydantic error."""
    loc = [str(x) for x in err["loc"] if str(x) not in CONTROLLER_TYPES]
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
        msg = f"unknown controller type {tag!r}; expected one of {', '.join(CONTROLLER_TYPES)}"
    elif kind == "union_tag_not_found":
        msg = f"missing 'type'; expected one of {', '.join(CONTROLLER_TYPES)}"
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


def _allowed_keys(loc: tuple[Any, ...], data: Any) -> list[str]:
    """Keys the schema accepts at the parent of ``loc``, for 'did you mean'."""
    schema: Any = Scenario
    node = data
    for part in loc[:-1]:
        if str(part) in CONTROLLER_TYPES:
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
            ann = PARAMS.get(model) if isinstance(model, str) else None
        args = getattr(ann, "__args__", None)
        if args:
            ann = next((a for a in args if hasattr(a, "model_fields")), ann)
        schema = ann
    return list(getattr(schema, "model_fields", {}))


def _controller_class(kind: Any) -> Any:
    return _CONTROLLER_CLASSES.get(kind) if isinstance(kind, str) else None


def _errors(exc: ValidationError, data: Any, prefix: tuple[Any, ...] = ()) -> list[str]:
    lines = []
    for details in exc.errors():
        err: dict[str, Any] = dict(details)
        err["loc"] = prefix + tuple(err["loc"])
        key, msg = _message(err)
        if err["type"] == "extra_forbidden":
            msg += _suggest(key, [k for k in _allowed_keys(err["loc"], data) if k != "type"])
        lines.append(f"{key}: {msg}" if key else msg)
    return lines


def parse(data: Any, *, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping; raise ScenarioError listing every problem."""
    if not isinstance(data, dict):
        raise ScenarioError(f"expected a mapping of keys at the top level, got {type(data).__name__}",
                            source=source)
    problems: list[str] = []
    scenario = None
    try:
        scenario = Scenario.model_validate({**data, "source": source})
    except ValidationError as exc:
        problems += _errors(exc, data)
    model = data.get("model")
    params = data.get("params", {})
    if isinstance(model, str) and model in PARAMS:
        if not isinstance(params, dict):
            problems.append(f"params: expected a mapping, got {type(params).__name__}")
        else:
            try:
                PARAMS[model].model_validate(params)
            except ValidationError as exc:
                problems += _errors(exc, data, prefix=("params",))
    if problems:
        raise ScenarioError("; ".join(dict.fromkeys(problems)), source=source)
    assert scenario is not None
    if not scenario.name:  # not model_copy: that would validate all over again
        scenario = BaseModel.model_copy(scenario, update={"name": Path(source).stem})
    _check_timing(scenario)
    return scenario


# Most physics steps a scenario may ask for: beyond 2^53 a float step count is no longer
# a whole number, and far before it no run fits in memory (sim.memory refuses it).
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
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{where}not valid YAML: {problem}", source=source) from None
    return parse(data, source=source)
