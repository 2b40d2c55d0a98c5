"""Model build: one MJCF file per robot, its exam symbols applied through ``mujoco.MjSpec``.

Every variant of a robot is the same file with other numbers: this module is the one
place that maps an exam symbol to the MJCF element it sets. Nothing else edits a model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from sim.errors import ScenarioError
from sim.params import PARAMS, Planar3RParams, PRSegmentParams, RPRParams

MJCF_DIR = Path(__file__).resolve().parent.parent / "mjcf"

# Inertia about a thin rod's own axis, relative to the transverse one: it never enters
# planar motion, and MuJoCo needs every principal inertia positive (and A + B >= C).
_AXIAL = 1e-6

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclass(frozen=True)
class Robot:
    """A compiled robot: the MuJoCo model and the parameters it was built from.

    Attributes:
        name: "rpr", "pr_segment" or "planar3r".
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


def _rod(body: Any, *, length: float, mass: float, axis: int) -> None:
    """Explicit inertia of a uniform thin rod along local ``axis`` (0: x, 1: y)."""
    i = mass * length**2 / 12.0
    inertia = [i, i, i]
    inertia[axis] = _AXIAL * i
    pos = [0.0, 0.0, 0.0]
    pos[axis] = length / 2.0 if axis == 0 else -length / 2.0
    body.ipos = pos
    body.mass = mass
    body.inertia = inertia
    body.explicitinertial = True


def _actuator_limits(spec: mujoco.MjSpec, names: list[str], tau_max: Any) -> None:
    for name, limit in zip(names, tau_max or [None] * len(names), strict=True):
        act = spec.actuator(name)
        if limit is None:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-limit, limit]


def _build_rpr(spec: mujoco.MjSpec, p: RPRParams, obstacle: Any) -> None:
    link1, link2, link3 = spec.body("link1"), spec.body("link2"), spec.body("link3")
    _rod(link1, length=p.l1, mass=p.m1, axis=0)
    spec.geom("link1_geom").fromto = [0, 0, 0, p.l1, 0, 0]
    link2.pos = [p.l1, 0, 0]
    _rod(link2, length=p.l2, mass=p.m2, axis=1)
    spec.geom("link2_geom").fromto = [0, -p.l2, 0, 0, 0, 0]
    spec.joint("q2").range = [0.0, p.l2]  # the sleeve at link 1's end stays on link 2
    _rod(link3, length=p.l3, mass=p.m3, axis=0)
    spec.geom("link3_geom").fromto = [0, 0, 0, p.l3, 0, 0]
    payload = spec.body("payload")
    payload.pos = [p.l3, 0, 0]
    # A massless payload is simply absent: MuJoCo accepts a zero-mass fixed body.
    payload.mass = p.mp
    payload.inertia = [p.Ip, p.Ip, p.Ip]
    _actuator_limits(spec, ["tau1", "tau2", "tau3"], p.tau_max)
    if obstacle is not None:
        cx, cy = obstacle.center
        spec.worldbody.add_geom(
            name="obstacle",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[obstacle.radius, 0.04, 0],
            pos=[cx, cy, 0],
            rgba=[0.85, 0.2, 0.2, 0.6],
            # Not a collider: exercise 1 measures the clearance of the links as thin rods
            # (eq. (7)) and reports a collision instead of letting contacts hide it.
            contype=0,
            conaffinity=0,
        )


def _build_pr_segment(spec: mujoco.MjSpec, p: PRSegmentParams, obstacle: Any) -> None:
    spec.option.gravity = [0, 0, -p.g0]
    spec.body("carriage").mass = p.m1
    link2 = spec.body("link2")
    link2.ipos = [p.d2, 0, 0]
    link2.mass = p.m2
    link2.inertia = [_AXIAL * p.I2, p.I2, p.I2]
    spec.geom("link2_geom").fromto = [0, 0, 0, p.L, 0, 0]
    spec.site("ee").pos = [p.L, 0, 0]
    (xa, ya), (xb, yb) = p.A, p.B
    delta = math.hypot(xb - xa, yb - ya)
    if delta == 0:
        raise ScenarioError("expected A and B to be distinct points, got A = B", key="params.B")
    spec.body("guide").pos = [xa, 0, ya]
    spec.joint("s").axis = [(xb - xa) / delta, 0, (yb - ya) / delta]
    spec.site("A").pos = [xa, 0, ya]
    spec.site("B").pos = [xb, 0, yb]
    spec.geom("segment").fromto = [xa, 0, ya, xb, 0, yb]
    _actuator_limits(spec, ["f1", "tau2"], p.tau_max)


def _build_planar3r(spec: mujoco.MjSpec, p: Planar3RParams, obstacle: Any) -> None:
    spec.option.gravity = [0, 0, -p.g0]
    prev_length = 0.0
    for i, (length, mass) in enumerate(zip(p.l, p.m, strict=True), start=1):
        body = spec.body(f"link{i}")
        if i > 1:
            body.pos = [prev_length, 0, 0]
        _rod(body, length=length, mass=mass, axis=0)
        spec.geom(f"link{i}_geom").fromto = [0, 0, 0, length, 0, 0]
        prev_length = length
    spec.site("ee").pos = [p.l[-1], 0, 0]
    _actuator_limits(spec, ["tau1", "tau2", "tau3"], p.tau_max)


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


_BUILDERS: dict[str, tuple[Callable[[mujoco.MjSpec, Any, Any], None], tuple[str, ...]]] = {
    "rpr": (_build_rpr, ("q1", "q2", "q3")),
    "pr_segment": (_build_pr_segment, ("q1", "q2")),
    "planar3r": (_build_planar3r, ("q1", "q2", "q3")),
}


def build(
    name: str,
    params: Any = None,
    *,
    obstacle: Any = None,
    timestep: float = 1e-3,
    integrator: str = "euler",
    mjcf_dir: Path | None = None,
) -> Robot:
    """Compile robot ``name`` with ``params`` (defaults: the exam's data).

    Args:
        name: "rpr", "pr_segment" or "planar3r".
        params: an instance of the robot's class in sim.params, a mapping of overrides,
            or None for the exam's data.
        obstacle: sim.scenario.Obstacle (rpr only) or None.
        timestep: physics timestep [s].
        integrator: "euler" or "implicitfast".
        mjcf_dir: folder of the MJCF files (default: the project's mjcf/).

    Raises:
        ScenarioError: unknown robot, a missing or malformed MJCF file (MuJoCo's message),
            or parameters MuJoCo rejects.
    """
    if name not in _BUILDERS:
        raise ScenarioError(f"unknown model {name!r}; expected one of {', '.join(_BUILDERS)}",
                            key="model")
    builder, joints = _BUILDERS[name]
    cls = PARAMS[name]
    if params is None:
        params = cls()
    elif not isinstance(params, cls):
        params = cls.model_validate(params)
    path = (mjcf_dir or MJCF_DIR) / f"{name}.xml"
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except (ValueError, OSError) as exc:  # MuJoCo reports XML and file errors as ValueError
        raise ScenarioError(f"cannot load MJCF: {exc}", source=str(path)) from None
    builder(spec, params, obstacle)
    _joint_ranges(spec, joints, params.joint_range)
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ScenarioError(f"MuJoCo rejected the model: {exc}", source=str(path)) from None
    return Robot(name=name, params=params, model=model, joints=joints)


def full_mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Dense M(q) (nv, nv) from MuJoCo's factorized inertia (mj_fullM)."""
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out
