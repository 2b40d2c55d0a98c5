"""The arm of n = 3 revolute joints of exercise 2, in the vertical plane, as data.

The plane is the world's x-z plane; joint axes are -y, so q_i > 0 turns a link from +x
towards +z, and q = 0 is the arm stretched horizontally. Gravity is -g0 along z.
"""

from __future__ import annotations

from typing import Any

from sim.params import Planar3RParams
from sim.robots import RobotDefinition
from sim.robots.planar_chain import Link, PlanarChain

CHAIN = PlanarChain(
    name="planar3r",
    links=(Link("R", "l.0", "m.0"), Link("R", "l.1", "m.1"), Link("R", "l.2", "m.2")),
    plane="xz",
    gravity="g0",
)



def vary(base: Planar3RParams, rng: Any) -> dict[str, Any]:
    """A grading variant's parameters: lengths +/-10 %, masses +/-20 %."""
    return {"l": [x * float(rng.uniform(0.9, 1.1)) for x in base.l],
            "m": [x * float(rng.uniform(0.8, 1.2)) for x in base.m]}


ROBOT = RobotDefinition(
    name="planar3r",
    params=Planar3RParams,
    spec=CHAIN.spec,
    joints=CHAIN.joints,
    actuators=CHAIN.actuators,
    plane=CHAIN.plane,
    closed_forms="sim.analytic.planar3r",
    description="sim.symbolic.description:PLANAR3R",
    home=(0.0, 0.0, 0.0),
    vary=vary,
    doc="arm of 3 revolute joints in the vertical plane (exercise 2)",
)
