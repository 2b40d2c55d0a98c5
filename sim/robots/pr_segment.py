"""The vertical PR of exercise 3, its end effector held on the line through A and B.

The model is mjcf/pr_segment.xml (its comment explains the guide and the fidelity of the
constraint); :func:`spec` writes a scenario's parameters into it. Exam coordinates (x, y),
y vertical, are the world's (x, z).
"""

from __future__ import annotations

import math
from typing import Any

from sim import resources
from sim.errors import ScenarioError
from sim.params import PRSegmentParams
from sim.robots import RobotDefinition, motor_limits
from sim.robots.planar_chain import AXIAL

MJCF = resources.path("mjcf", "pr_segment.xml")


def spec(p: PRSegmentParams) -> Any:
    """mjcf/pr_segment.xml with the parameters applied and the rail placed on A, B."""
    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(str(MJCF))
    except (ValueError, OSError) as exc:  # MuJoCo reports XML and file errors as ValueError
        raise ScenarioError(f"cannot load MJCF: {exc}", source=str(MJCF)) from None
    spec.option.gravity = [0, 0, -p.g0]
    spec.body("carriage").mass = p.m1
    link2 = spec.body("link2")
    link2.ipos = [p.d2, 0, 0]
    link2.mass = p.m2
    link2.inertia = [AXIAL * p.I2, p.I2, p.I2]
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
    motor_limits(spec, ("f1", "tau2"), p.tau_max)
    return spec


ROBOT = RobotDefinition(
    name="pr_segment",
    params=PRSegmentParams,
    spec=spec,
    joints=("q1", "q2"),
    actuators=("f1", "tau2"),
    plane="xz",
    closed_forms="sim.analytic.pr_segment",
    description="sim.symbolic.description:PR_SEGMENT",
    source=str(MJCF),
    doc="vertical PR whose end effector is held on segment AB (exercise 3)",
)
