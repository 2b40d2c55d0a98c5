"""The planar RPR of exercise 1, on a horizontal plane, as data: a planar R-P-R chain.

Exam coordinates (x, y) are the world's (x, y); the joint axes are vertical, so gravity
does no work. Link 2 slides through the end of link 1, perpendicular to it, and spans
q2 - l2 ... q2 along that direction; the payload (mp, Ip) sits at P:

    p = (l1 c1 - q2 s1 + l3 c13,  l1 s1 + q2 c1 + l3 s13).
"""

from __future__ import annotations

from typing import Any

from sim.params import RPRParams
from sim.robots import RobotDefinition
from sim.robots.planar_chain import Link, PlanarChain

CHAIN = PlanarChain(
    name="rpr",
    links=(Link("R", "l1", "m1"), Link("P", "l2", "m2", slide="normal"), Link("R", "l3", "m3")),
    plane="xy",
    payload=("mp", "Ip"),
    radius=0.015,
)


# The rods whose distance to the obstacle is H_obs (exercise 1): link 1 from the base to
# (l1, 0), link 2 from (l1, q2 - l2) to (l1, q2), link 3 from (l1, q2) along q3, in link 1's
# frame. The law and the judge both read them here.
LINK_GEOMS: tuple[str, ...] = CHAIN.link_geoms


def vary(base: RPRParams, rng: Any) -> dict[str, Any]:
    """A grading variant's parameters: lengths +/-10 %, masses +/-20 %, payload +/-50 %."""
    out: dict[str, Any] = {k: getattr(base, k) * float(rng.uniform(0.9, 1.1))
                           for k in ("l1", "l2", "l3")}
    out.update({k: getattr(base, k) * float(rng.uniform(0.8, 1.2)) for k in ("m1", "m2", "m3")})
    out["mp"] = base.mp * float(rng.uniform(0.5, 1.5))
    out["Ip"] = base.Ip * float(rng.uniform(0.5, 1.5))
    return out


ROBOT = RobotDefinition(
    name="rpr",
    params=RPRParams,
    spec=CHAIN.spec,
    joints=CHAIN.joints,
    actuators=CHAIN.actuators,
    plane=CHAIN.plane,
    closed_forms="sim.analytic.rpr",
    description="sim.symbolic.description:RPR",
    home=(0.78539816, 0.25, -0.78539816),
    prismatic=CHAIN.prismatic,
    vary=vary,
    doc="planar RPR on a horizontal plane with a payload (exercise 1)",
)
