"""The robot registry: every robot the testbed can build is one record, a RobotDefinition.

A record names the robot, how to make its MuJoCo model (an MJCF file, or a builder such as
sim.robots.planar_chain), the schema of its parameters (the exam's symbols with defaults
and units, a class of sim.params), its joint and actuator names, its plane (which world
axes are the exam's x and y), its camera, and where it has them, its closed forms
(sim.analytic) and its symbolic description (sim.symbolic.description).

The built-in robots are sim/robots/rpr.py, planar3r.py and pr_segment.py. A new one is
registered with :func:`register` from a plug-in (a scenario's ``plugins: [file.py]``, or
a package's entry point in the group ``testbed.robots``), or named directly by a scenario
as a plain MJCF file: ``model: {mjcf: robot.xml, plane: xz}`` (:func:`from_mjcf`).

Nothing here imports MuJoCo: a record's ``spec`` does, when a model is built.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from sim import plugins
from sim.errors import ScenarioError
from sim.params import MjcfParams, RobotParams

Plane = Literal["xy", "xz"]

# World axes (indices of x, y, z) of the exam's (x, y) for each plane.
PLANE_AXES: dict[str, tuple[int, int]] = {"xy": (0, 1), "xz": (0, 2)}
# Free-camera angles [deg] facing each plane.
PLANE_CAMERAS: dict[str, dict[str, float]] = {
    "xy": {"azimuth": 90.0, "elevation": -90.0},
    "xz": {"azimuth": 90.0, "elevation": 0.0},
}
ENTRY_POINT_GROUP = "testbed.robots"
_BUILTIN = ("sim.robots.rpr", "sim.robots.planar3r", "sim.robots.pr_segment")


@dataclass(frozen=True)
class RobotDefinition:
    """One robot of the registry.

    Attributes:
        name: what a scenario's ``model:`` says.
        params: the parameter schema, a pydantic model of sim.params (its fields are
            the exam's symbols, each with its default and unit; sim.params.MjcfParams
            for a robot whose numbers are its file's).
        spec: params -> a mujoco.MjSpec with the parameters applied (the timestep,
            integrator and joint ranges are set by sim.model.build afterwards).
        joints: the robot's joints, in qpos order (a joint of the model that is not the
            robot's, such as exercise 3's guide, is not listed).
        actuators: its actuators, in ctrl order.
        plane: which world plane holds the exam's (x, y): "xy" (horizontal) or "xz".
        camera: free-camera angles [deg] for stills; default faces the plane.
        closed_forms: module of the robot's closed forms (sim.analytic.rpr...), or None.
        description: its sim.symbolic.description.RobotDescription (or "module:NAME" of
            one, imported when first needed), for the derived p, J, M, c, g and their
            checks against MuJoCo (``testbed derive NAME --check``).
        home: the configuration pictured when a scenario gives none.
        prismatic: indices of its prismatic joints (a variant scales them, not shifts).
        vary: ``(params, rng) -> {field: value}``, the robot's parameters of a hidden
            variant of ``testbed grade`` (sim.grading.variants); None: kept as they are.
        source: the file that registered it (for messages).
    """

    name: str
    params: type[RobotParams]
    spec: Callable[[Any], Any]
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    plane: Plane = "xz"
    camera: Mapping[str, float] | None = None
    closed_forms: str | None = None
    description: Any = None
    home: tuple[float, ...] | None = None
    prismatic: tuple[int, ...] = ()
    vary: Callable[[Any, Any], dict[str, Any]] | None = None
    source: str = ""
    doc: str = field(default="", compare=False)

    @property
    def plane_axes(self) -> tuple[int, int]:
        """World axes (0: x, 1: y, 2: z) of the exam's x and y."""
        return PLANE_AXES[self.plane]

    @property
    def camera_angles(self) -> dict[str, float]:
        """Free-camera angles [deg] for stills of the robot."""
        return dict(self.camera) if self.camera is not None else dict(PLANE_CAMERAS[self.plane])

    def validate_params(self, params: Any) -> RobotParams:
        """``params`` (a mapping, an instance or None) as the validated parameter set."""
        if params is None:
            return self.params()
        if isinstance(params, self.params):
            return params
        return self.params.model_validate(params)


_REGISTRY: dict[str, RobotDefinition] = {}
_loaded = False


def register(robot: RobotDefinition, *, replace: bool = False) -> RobotDefinition:
    """Add ``robot`` to the registry and return it.

    Raises:
        ValueError: a robot of that name is registered already (and ``replace`` is False).
    """
    _load()
    old = _REGISTRY.get(robot.name)
    if old is not None and old != robot and not replace:
        raise ValueError(f"a robot named {robot.name!r} is registered already"
                         f"{f' (by {old.source})' if old.source else ''}")
    _REGISTRY[robot.name] = robot
    return robot


def unregister(name: str) -> None:
    """Remove a robot (for tests and notebooks that redefine one)."""
    _REGISTRY.pop(name, None)


def get(name: str) -> RobotDefinition:
    """The robot registered as ``name``.

    Raises:
        ScenarioError: no such robot (key ``model``; the message lists the known ones).
    """
    _load()
    if name not in _REGISTRY:
        raise ScenarioError(f"unknown model {name!r}; expected one of {', '.join(names())}, or "
                            "{mjcf: FILE.xml, plane: xy | xz}", key="model")
    return _REGISTRY[name]


def names() -> tuple[str, ...]:
    """Names of the registered robots."""
    _load()
    return tuple(_REGISTRY)


def _load() -> None:
    """Register the built-in robots, then those of installed plug-ins (once)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    for module in _BUILTIN:
        robot = importlib.import_module(module).ROBOT
        _REGISTRY.setdefault(robot.name, robot)
    for robot in plugins.entry_point_objects(ENTRY_POINT_GROUP, RobotDefinition):
        _REGISTRY.setdefault(robot.name, robot)


_MJCF_CACHE: dict[tuple[str, float, str, str | None], RobotDefinition] = {}


def from_mjcf(path: str | Path, *, plane: Plane, name: str | None = None,
              source: str = "") -> RobotDefinition:
    """A robot from a plain MJCF file, whose parameters are the file's numbers.

    Its joints are every hinge and slide joint of the file in qpos order, its actuators
    every actuator. Only ``params.joint_range`` (and nothing else) applies to it.

    Raises:
        ScenarioError: the file cannot be read or MuJoCo rejects it (key ``model.mjcf``).
    """
    import mujoco

    path = Path(path)
    try:
        key = (str(path.resolve()), path.stat().st_mtime, plane, name)
    except OSError:
        raise ScenarioError(f"no such MJCF file: {path}", source=source, key="model.mjcf") from None
    if key in _MJCF_CACHE:
        return _MJCF_CACHE[key]
    try:
        model = mujoco.MjSpec.from_file(str(path)).compile()
    except (ValueError, OSError) as exc:
        raise ScenarioError(f"cannot load MJCF {path}: {exc}", source=source,
                            key="model.mjcf") from None
    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    joints = tuple(model.joint(i).name for i in range(model.njnt) if int(model.jnt_type[i]) in kinds)
    if any(not j for j in joints):
        raise ScenarioError("expected every hinge and slide joint of the file to have a name",
                            source=source, key="model.mjcf")
    actuators = tuple(model.actuator(i).name for i in range(model.nu))
    text = str(path)

    def spec(params: Any) -> Any:
        return mujoco.MjSpec.from_file(text)

    robot = RobotDefinition(name=name or path.stem, params=MjcfParams, spec=spec, joints=joints,
                            actuators=actuators, plane=plane, source=text)
    _MJCF_CACHE[key] = robot
    return robot


def motor_limits(spec: Any, actuators: Any, limits: Any) -> None:
    """Limit each named actuator of a mujoco.MjSpec to +/- its entry of ``limits``.

    ``limits``: one positive number per actuator, or None (every one unlimited).
    """
    import mujoco

    for name, limit in zip(actuators, limits or [None] * len(actuators), strict=True):
        act = spec.actuator(name)
        if limit is None:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-limit, limit]


def resolve(model: Any, *, source: str = "") -> RobotDefinition:
    """The robot a scenario's ``model:`` names: a registered name, or an MJCF mapping.

    A relative ``mjcf`` path is taken from the scenario file's folder.
    """
    if isinstance(model, str):
        return get(model)
    path = Path(model.mjcf)
    if not path.is_absolute() and source and not source.startswith("<"):
        path = Path(source).parent / path
    return from_mjcf(path, plane=model.plane, name=model.name, source=source)
