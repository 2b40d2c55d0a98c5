"""Model build: a robot of the registry (sim.robots) compiled with a scenario's numbers.

The robot's record makes its ``mujoco.MjSpec`` with the exam's symbols applied (the one
place that maps a symbol to the element it sets); this module adds what every run needs
(joint ranges, timestep, integrator, autoreset off) and the scene's obstacle, and
compiles it. Nothing else edits a model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from sim import resources, robots
from sim.errors import ScenarioError
from sim.robots import RobotDefinition

MJCF_DIR = resources.path("mjcf")  # the packaged MJCF files

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclass(frozen=True)
class Robot:
    """A compiled robot: the MuJoCo model and the parameters it was built from.

    Attributes:
        name: the robot's name in the registry (sim.robots).
        params: the validated parameter set (sim.params).
        model: the compiled MjModel.
        joints: names of the robot's joints, in qpos order (the guide of pr_segment is
            not one of them).
        n: number of robot joints.
    """

    name: str
    params: Any
    model: mujoco.MjModel
    joints: tuple[str, ...]
    definition: RobotDefinition | None = None

    @property
    def n(self) -> int:
        """Number of robot joints."""
        return len(self.joints)

    def joint_range(self, i: int) -> tuple[float, float] | None:
        """Range of robot joint i, or None when it is unlimited."""
        j = self.model.joint(self.joints[i])
        if not j.limited[0]:
            return None
        return float(j.range[0]), float(j.range[1])


def _add_obstacle(spec: mujoco.MjSpec, obstacle: Any, plane_axes: tuple[int, int]) -> None:
    """A circular obstacle in the robot's plane, pictured as a flat cylinder (no collider)."""
    cx, cy = obstacle.center
    pos = [0.0, 0.0, 0.0]
    pos[plane_axes[0]], pos[plane_axes[1]] = cx, cy
    normal = [0.0, 0.0, 0.0]
    normal[3 - plane_axes[0] - plane_axes[1]] = 1.0
    spec.worldbody.add_geom(
        name="obstacle",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[obstacle.radius, 0.04, 0],
        pos=pos,
        zaxis=normal,
        rgba=[0.85, 0.2, 0.2, 0.6],
        # Not a collider: exercise 1 measures the clearance of the links as thin rods
        # (eq. (7)) and reports a collision instead of letting contacts hide it.
        contype=0,
        conaffinity=0,
    )


def _joint_ranges(spec: mujoco.MjSpec, joints: tuple[str, ...],
                  ranges: dict[str, tuple[float, ...]]) -> None:
    """Limit the joints a scenario gives a range (``params.joint_range``); others keep the file's."""
    for name, (lo, hi) in ranges.items():
        key = f"params.joint_range.{name}"
        if name not in joints:
            raise ScenarioError(f"unknown joint; expected one of {', '.join(joints)}", key=key)
        joint = spec.joint(name)
        if joint.limited == mujoco.mjtLimited.mjLIMITED_TRUE or (
                joint.limited == mujoco.mjtLimited.mjLIMITED_AUTO and joint.range[0] < joint.range[1]):
            own_lo, own_hi = float(joint.range[0]), float(joint.range[1])
            if not own_lo <= lo < hi <= own_hi:
                raise ScenarioError(f"expected a range inside the joint's own [{own_lo:.6g}, "
                                    f"{own_hi:.6g}], got [{lo:.6g}, {hi:.6g}]", key=key)
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.range = [lo, hi]


def build(
    name: str | RobotDefinition,
    params: Any = None,
    *,
    obstacle: Any = None,
    timestep: float = 1e-3,
    integrator: str = "euler",
) -> Robot:
    """Compile robot ``name`` of the registry (sim.robots) with ``params``.

    Args:
        name: a registered robot's name, or its RobotDefinition.
        params: an instance of the robot's parameter class (sim.params), a mapping of
            overrides, or None for its defaults (the exam's data).
        obstacle: a circle in the robot's plane (``center``, ``radius``), pictured as a
            non-colliding cylinder; None for none.
        timestep: physics timestep [s].
        integrator: "euler" or "implicitfast".

    Raises:
        ScenarioError: unknown robot, a missing or malformed MJCF file (MuJoCo's message),
            or parameters MuJoCo rejects.
    """
    definition = robots.get(name) if isinstance(name, str) else name
    params = definition.validate_params(params)
    spec = definition.spec(params)
    if obstacle is not None:
        _add_obstacle(spec, obstacle, definition.plane_axes)
    joints = definition.joints
    _joint_ranges(spec, joints, params.joint_range)
    if definition.home is not None and not spec.keys:
        spec.add_key(name="home", qpos=list(definition.home))
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    where = definition.source or None
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ScenarioError(f"MuJoCo rejected the model: {exc}", source=where) from None
    for kind, names in ((mujoco.mjtObj.mjOBJ_JOINT, joints),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, definition.actuators)):
        missing = [n for n in names if mujoco.mj_name2id(model, kind, n) < 0]
        if missing:
            raise ScenarioError(f"robot {definition.name!r} names {', '.join(missing)}, which "
                                "its model does not have", source=where, key="model")
    return Robot(name=definition.name, params=params, model=model, joints=joints,
                 definition=definition)


def full_mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Dense M(q) (nv, nv) from MuJoCo's factorized inertia (mj_fullM)."""
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out
